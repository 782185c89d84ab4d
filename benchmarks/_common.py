"""What the benchmark's scripts (``benchmark*.py`` and ``results_pages.py``) share.

- :func:`write_text_atomically`: a file is either absent or complete (a killed benchmark never
  leaves a half-written result that would count as finished);
- :func:`dashed`: rl-zoo3's folder and file name of an env id; :func:`figure_name`: a task's figure;
- :data:`DIRECTIONS` and :func:`better`: which way each task metric is better.
"""

from __future__ import annotations

import pathlib

from sb3_maddpg.common.persistence.files import write_atomically

#: Which way each task metric (``evaluate_agents``' summary, and ``is_success``) is better. ``"none"``:
#: no single direction. In the competitive tasks (keep-away, physical deception, predator-prey, covert
#: communication) one algorithm trains both teams, so a metric of one team's success against the other
#: (the adversary's, Eve's, the touches) measures the balance of two learners, not the algorithm.
DIRECTIONS: dict[str, str] = {
    **dict.fromkeys(
        [
            "return",
            "is_success",
            "success",
            "target_reached",
            "target_touched",
            "target_touched_ever",
            "target_nearest",
            "occupied_landmarks",
            "bob_accuracy",
            "bob_correct",
            "agents_in_goal",
            "doors_open",
            "doors_passed",
            "furthest_room",
            "pois_observed",
            "global_reward",
            "coverage",
            "on_contour",
            "inside",
            "mean_distance",  # filling: the signed distance, positive inside the contour
        ],
        "higher",
    ),
    **dict.fromkeys(
        [
            "target_distance",
            "target_distance_mean",
            "landmark_distance",
            "landmark_distance_mean",
            "collisions",
            "collisions_step",
            "episode_length",
            "bob_error",
            "mean_abs_distance",
        ],
        "lower",
    ),
}


def better(metric: str) -> str:
    """``"higher"``, ``"lower"`` or ``"none"`` (a team's return ``return/<team>``, a metric of a competitive
    task's balance, or a metric not in :data:`DIRECTIONS`)."""
    return DIRECTIONS.get(metric, "none")


def dashed(env_id: str) -> str:
    """rl-zoo3's name for an env id in folder and file names (``sb3_maddpg/X-v0`` -> ``sb3_maddpg-X-v0``)."""
    return env_id.replace("/", "-")


def figure_name(env_id: str, kind: str) -> str:
    """The file name of ``benchmark_stats.py``'s figure of a task: ``kind`` ``profiles`` (performance profiles)
    or ``curves`` (sample-efficiency curves), e.g. ``sb3_maddpg-SimpleSpread-v0_curves.png``; the results
    pages find them by it."""
    return f"{dashed(env_id)}_{kind}.png"


def write_text_atomically(path: pathlib.Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path`` and rename it into place."""
    write_atomically(path, path.suffix.lstrip(".") or "txt", lambda temporary: pathlib.Path(temporary).write_text(text))
