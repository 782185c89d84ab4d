"""Cross-play of one competitive task and seed of ``benchmark.py``: one algorithm's team against another's.

``benchmark.py`` runs this in a process of its own for each (task, seed) with pairings to evaluate,
after the grid's runs (so that ``--jobs`` of them run side by side)::

    python benchmarks/benchmark_crossplay.py OUT_DIR --env sb3_maddpg/SimpleTag-v0 --seed 0 --team adversary \\
        --runs maddpg=RUNS/maddpg/.../seed0 iddpg=RUNS/iddpg/.../seed0 --pairs maddpg:iddpg iddpg:maddpg

For each pairing ``X:Y`` the agents of ``--team`` (the adversaries, or Eve) act with run ``X``'s final
model and the other agents with run ``Y``'s, deterministically, on the same held-out episodes as the
self-play evaluation (``--episodes`` resets seeded ``--episode-seed`` on), in the env the runs trained
on (their ``config.yml``'s ``env_kwargs``, which must agree). Each model sees the observations
normalised with **its own** run's final ``VecNormalize`` statistics, as it did in training (a model
whose entry does not normalise sees them raw). Metrics: ``benchmark_evaluate.py``'s (the return,
``return/<team>``, the task's metrics, ``is_success``) and ``team_return`` / ``other_return``: the
mean over the agents of ``--team`` (of the others) of their episode returns, the roles' scores of
the MADDPG paper's Figure 5.

It writes ``OUT_DIR/<X>-vs-<Y>.json`` atomically for each pairing as it finishes, with the SHA-256 of
both models (``benchmark.py`` redoes a pairing whose runs were trained again).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pathlib
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from _common import write_text_atomically
from benchmark_evaluate import SuccessRecorder, model_path, run_env_kwargs, run_folder, run_statistics
from stable_baselines3.common.vec_env import VecNormalize

from sb3_maddpg.common.evaluation import evaluate_agents
from sb3_maddpg.zoo.registration import ZOO_ALGOS


class TeamMix:
    """Acts the agents where ``in_team`` is true with ``team_model`` and the others with ``other_model``, each on
    the observation normalised with its own statistics (``VecNormalize`` or ``None``: raw).

    :param team_model: the model of the team's agents (anything with SB3's ``predict`` on the joint observation)
    :param team_statistics: the statistics ``team_model`` was trained under
    :param other_model: the model of the other agents
    :param other_statistics: the statistics ``other_model`` was trained under
    :param in_team: ``(n_agents,)`` booleans, the agents of the team
    """

    def __init__(
        self,
        team_model: Any,
        team_statistics: VecNormalize | None,
        other_model: Any,
        other_statistics: VecNormalize | None,
        in_team: np.ndarray,
    ) -> None:
        self.members = ((team_model, team_statistics), (other_model, other_statistics))
        self.in_team = np.asarray(in_team, dtype=bool)

    @staticmethod
    def seen(observation: np.ndarray, statistics: VecNormalize | None) -> np.ndarray:
        """The observation as a model trained under ``statistics`` saw its observations."""
        return observation if statistics is None or not statistics.norm_obs else statistics.normalize_obs(observation)

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, None]:
        (team_model, team_statistics), (other_model, other_statistics) = self.members
        team_action = team_model.predict(self.seen(observation, team_statistics), state, episode_start, deterministic)
        action = other_model.predict(self.seen(observation, other_statistics), state, episode_start, deterministic)
        action = np.array(action[0], copy=True)
        action[self.in_team] = team_action[0][self.in_team]
        return action, None


def file_digest(path: pathlib.Path) -> str:
    """The SHA-256 of a file (a model: which training a pairing's figures belong to)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def crossplay_metrics(policy: TeamMix, env: SuccessRecorder, episodes: int, episode_seed: int) -> dict[str, float]:
    """The self-play evaluation's metrics of ``policy`` with each role's mean agent return."""
    result = evaluate_agents(policy, env, episodes, seed=episode_seed)
    returns = result.agent_returns.mean(axis=0)
    metrics = result.summary()
    if len(env.successes) == episodes:
        metrics["is_success"] = float(np.mean(env.successes))
    metrics["team_return"] = float(returns[policy.in_team].mean())
    metrics["other_return"] = float(returns[~policy.in_team].mean())
    return metrics


def pairing_file(out_dir: pathlib.Path, team_algo: str, other_algo: str) -> pathlib.Path:
    return out_dir / f"{team_algo}-vs-{other_algo}.json"


def parse_runs(tokens: list[str]) -> dict[str, pathlib.Path]:
    """``ALGO=RUN_DIR`` tokens as a dictionary."""
    runs = {}
    for token in tokens:
        algo, separator, folder = token.partition("=")
        if not separator or algo not in ZOO_ALGOS:
            raise SystemExit(f"--runs takes ALGO=RUN_DIR with ALGO in {sorted(ZOO_ALGOS)}, not {token!r}")
        runs[algo] = pathlib.Path(folder)
    return runs


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out_dir", type=pathlib.Path, help="where the pairings' JSON files go")
    parser.add_argument("--env", required=True)
    parser.add_argument("--seed", type=int, required=True, help="the runs' training seed (recorded)")
    parser.add_argument("--team", required=True, help="the team whose agents act with the first model of a pair")
    parser.add_argument("--runs", nargs="+", required=True, help="ALGO=RUN_DIR: benchmark.py's run folders")
    parser.add_argument("--pairs", nargs="+", required=True, help="TEAM_ALGO:OTHER_ALGO")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--episode-seed", type=int, default=10_000)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    th.set_num_threads(args.threads)
    runs = parse_runs(args.runs)
    pairs = [tuple(pair.split(":")) for pair in args.pairs]
    if any(len(pair) != 2 or set(pair) - set(runs) for pair in pairs):
        raise SystemExit(f"--pairs takes TEAM_ALGO:OTHER_ALGO of the --runs' algorithms {sorted(runs)}: {args.pairs}")
    env_kwargs = {algo: run_env_kwargs(run_folder(folder, algo, args.env), args.env) for algo, folder in runs.items()}
    if len({json.dumps(kwargs, sort_keys=True) for kwargs in env_kwargs.values()}) > 1:
        raise SystemExit(f"The runs trained in different envs, so they cannot play together: {env_kwargs}")
    kwargs = next(iter(env_kwargs.values()))
    paths = {algo: model_path(folder, algo, args.env) for algo, folder in runs.items()}
    models = {algo: ZOO_ALGOS[algo].load(path, device="cpu") for algo, path in paths.items()}
    digests = {algo: file_digest(path) for algo, path in paths.items()}
    teams = gym.make(args.env, **kwargs).unwrapped.agent_spec.teams
    in_team = np.array([team == args.team for team in teams])
    if not in_team.any() or in_team.all():
        raise SystemExit(f"--team {args.team!r} must name some but not all of {args.env}'s agents' teams {teams}")
    args.out_dir.mkdir(parents=True, exist_ok=True)
    for team_algo, other_algo in pairs:
        env = SuccessRecorder(gym.make(args.env, **kwargs))  # a new one: its successes are this pairing's
        team_statistics = run_statistics(runs[team_algo], team_algo, args.env, env)
        other_statistics = run_statistics(runs[other_algo], other_algo, args.env, env)
        policy = TeamMix(models[team_algo], team_statistics, models[other_algo], other_statistics, in_team)
        result = {
            "env_id": args.env,
            "seed": args.seed,
            "team": args.team,
            "team_algorithm": team_algo,
            "other_algorithm": other_algo,
            "episodes": args.episodes,
            "episode_seed": args.episode_seed,
            "models": {"team": digests[team_algo], "other": digests[other_algo]},
            "env_kwargs": kwargs,
            "metrics": crossplay_metrics(policy, env, args.episodes, args.episode_seed),
        }
        write_text_atomically(pairing_file(args.out_dir, team_algo, other_algo), json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
