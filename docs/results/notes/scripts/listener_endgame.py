"""Where a trained speaker-listener model loses its touches: the listener's last tenth of the way.

Loads a MADDPG model of ``sb3_maddpg/SimpleSpeakerListener-v0`` (with simplex actions) and plays
``--episodes`` episodes from reset seed ``--episode-seed`` on. It prints:

- the touch rate (``target_touched`` at the last step) and the nearest-landmark rate, with the
  listener's actions read four ways: the deterministic ``softmax(logits)`` that evaluations use,
  a sharper ``softmax(4 * logits)``, the one-hot ``argmax``, and a Gumbel-softmax sample at
  temperature 1 (the training rollouts' reading);
- the mean distance to the target after steps 5, 10, 15, 20 and 25, and the median speed at the
  end (deterministic reading): a listener that parks short of the target has a small speed there;
- for the first ``--probes`` episodes, the offset from the target at which the listener's force
  along x changes sign, with its own velocity and the target's y offset set to zero and the other
  inputs those of the episode's last step: a set-point error of the actor, where 0 would be exact.

    python docs/results/notes/scripts/listener_endgame.py MODEL.zip [--episodes 200] [--episode-seed 100000]

``MODEL.zip`` is, for example, the final model of a ``benchmarks/time_to_headline.py`` run.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import torch as th

import sb3_maddpg  # noqa: F401
from sb3_maddpg import MADDPG
from sb3_maddpg.common.gumbel import sample_gumbel_softmax

ENV_ID = "sb3_maddpg/SimpleSpeakerListener-v0"
LISTENER = 1
#: The listener's observation: velocity (2), the three landmarks' offsets (6), the message (3).
LANDMARK_OFFSETS = slice(2, 8)


def reading(model: MADDPG, name: str) -> Callable:
    """The policy's ``_predict`` with the logits turned into probability vectors in the way ``name`` says."""
    policy = model.policy
    to_probabilities = {
        "softmax": lambda logits: logits.softmax(-1),
        "softmax x4": lambda logits: (4.0 * logits).softmax(-1),
        "argmax": lambda logits: th.nn.functional.one_hot(logits.argmax(-1), logits.shape[-1]).to(logits.dtype),
        "gumbel sample": lambda logits: sample_gumbel_softmax(logits, 1.0),
    }[name]

    def predict(observation: th.Tensor, deterministic: bool = True) -> th.Tensor:
        outputs = policy.actor(policy.features(observation.float()), None).transpose(0, 1)
        probabilities = to_probabilities(policy.mask_logits(outputs, policy.act_mask))
        return policy.mask_actions(2.0 * probabilities - 1.0, policy.act_mask)  # the [-1, 1] scale of predict

    return predict


def play(model: MADDPG, env: gym.Env, episodes: int, first_seed: int) -> dict[str, np.ndarray]:
    distances, touched, nearest, speeds, last_obs, targets = [], [], [], [], [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=first_seed + episode)
        target = int(np.argmax(obs[0][:3]))  # the speaker sees the target's colour; landmark k has colour k
        trajectory = []
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            trajectory.append(info["metrics"]["target_distance"])
            done = terminated or truncated
        distances.append(trajectory)
        touched.append(info["metrics"]["target_touched"])
        nearest.append(info["metrics"]["target_nearest"])
        speeds.append(float(np.linalg.norm(obs[LISTENER][:2])))
        last_obs.append(obs)
        targets.append(target)
    return {
        "distances": np.array(distances),
        "touched": np.array(touched),
        "nearest": np.array(nearest),
        "speeds": np.array(speeds),
        "last_obs": np.array(last_obs),
        "targets": np.array(targets),
    }


def zero_crossing(model: MADDPG, obs: np.ndarray, target: int) -> float:
    """The x offset of the target (landmark minus listener) at which the listener's x force changes sign."""
    offsets = np.linspace(-0.4, 0.4, 161)
    probes = np.repeat(obs[None], len(offsets), axis=0)
    probes[:, LISTENER, :2] = 0.0
    column = LANDMARK_OFFSETS.start + 2 * target
    probes[:, LISTENER, column], probes[:, LISTENER, column + 1] = offsets, 0.0
    actions, _ = model.predict(probes, deterministic=True)
    force = actions[:, LISTENER, 2] - actions[:, LISTENER, 1]  # mpe2: u_x = a[2] - a[1]
    crossing = np.flatnonzero(np.diff(np.sign(force)) != 0)
    return float(offsets[crossing[0]]) if len(crossing) else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", help="a MADDPG .zip of speaker-listener with simplex actions")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--episode-seed", type=int, default=100_000, help="the first episode's reset seed")
    parser.add_argument("--probes", type=int, default=5)
    args = parser.parse_args()
    th.set_num_threads(1)
    model = MADDPG.load(args.model, device="cpu")
    if not model.policy.simplex_actions:
        raise SystemExit("This reads the listener's probability vectors: give a model with simplex_actions=True.")
    env = gym.make(ENV_ID)
    deterministic = model.policy._predict
    for name in ["softmax", "softmax x4", "argmax", "gumbel sample"]:
        model.policy._predict = reading(model, name)
        th.manual_seed(0)
        result = play(model, env, args.episodes, args.episode_seed)
        print(f"{name:14s} touches {result['touched'].mean():6.1%}   nearest {result['nearest'].mean():6.1%}")
    model.policy._predict = deterministic
    result = play(model, env, args.episodes, args.episode_seed)
    mean_distance = result["distances"].mean(axis=0)
    steps = [5, 10, 15, 20, len(mean_distance)]
    print("mean distance after steps " + ", ".join(f"{s}: {mean_distance[s - 1]:.3f}" for s in steps))
    final = result["distances"][:, -1]
    speed = np.median(result["speeds"])
    print(f"final distance median {np.median(final):.3f}; listener speed at the end, median {speed:.4f}")
    crossings = [zero_crossing(model, result["last_obs"][k], result["targets"][k]) for k in range(args.probes)]
    print("x force changes sign at target offsets " + ", ".join(f"{c:+.3f}" for c in crossings) + " (exact: 0)")


if __name__ == "__main__":
    main()
