"""Reproduce the MADDPG paper's comparisons: one command per experiment.

    python benchmarks/reproduce.py speaker_listener --seeds 0 1 2 --timesteps 300000
    python benchmarks/reproduce.py speaker_listener --preset paper --seeds 0 --timesteps 625000
    python benchmarks/reproduce.py --list
    python benchmarks/reproduce.py speaker_listener --merge results/a/speaker_listener results/b/speaker_listener

``--merge`` joins the CSVs of runs made in separate processes (one seed each, say) into one
``--out/<experiment>/`` (the cross-play rows and scores too) and redraws the plots over all their seeds.

Each run trains MADDPG and IDDPG (and MATD3 with ``--algos``) with the same seeds, budget and hyperparameters, evaluates
the paper's metrics every ``--eval-every`` steps (20 episodes) and at the end (100 episodes,
deterministic policies, the same start states for every policy), and writes under
``--out/<experiment>/``:

- ``final.csv``: one row per (algorithm, seed) with every final metric and the CPU seconds;
- ``curves.csv``: the learning curves (algorithm, seed, timesteps, metrics);
- ``<metric>.png``: each curve's mean over seeds with a min-max band, and the random policy;
- ``<algo>_seed<seed>.zip``: the trained models (``MADDPG.load`` / ``IDDPG.load``);
- ``best.csv`` and ``<algo>_seed<seed>_best.zip`` (experiments with a ``best_metric``): the
  checkpoint whose learning-curve evaluation scored best, selected on the curve's episodes (reset
  seeds 100,000+) and evaluated on the final evaluation's (10,000+), with the step it was saved at;
- ``crossplay.csv`` (competitive tasks): for each seed, every pairing of one algorithm's
  ``crossplay_team`` (the adversaries, or predators) with the other team of each algorithm, over
  the same 100 evaluation episodes: the final metrics and each team's mean return;
  ``crossplay_normalised.csv``: the paper's Figure 5 scores from it (per seed and role, each
  algorithm's return rescaled between the role's worst and best pairing, averaged over opponents).

MPE episodes are 25 steps (PressurePlate's 500); the scalar return is the mean over agents of their rewards, summed
over the episode (state that when comparing with other reports).
"""

from __future__ import annotations

import argparse
import csv
import pathlib
import textwrap
import time
from dataclasses import dataclass, field, replace
from typing import Any

import gymnasium as gym
import matplotlib
import numpy as np
import torch as th

import sb3_maddpg  # noqa: F401
from sb3_maddpg import IDDPG, MADDPG, MATD3
from sb3_maddpg.common.callbacks import MetricsEvalCallback
from sb3_maddpg.common.evaluation import RandomPolicy, evaluate_agents
from sb3_maddpg.zoo.presets import FAST_HYPERPARAMS, PAPER_HYPERPARAMS, TD3_OPTIONS

matplotlib.use("Agg")
import matplotlib.pyplot as plt

#: MATD3 (twin critics, target smoothing, delayed actors by default) runs only when ``--algos`` names it.
ALGOS = {"MADDPG": MADDPG, "IDDPG": IDDPG, "MATD3": MATD3}
DEFAULT_ALGOS = ["MADDPG", "IDDPG"]
FAST = FAST_HYPERPARAMS
#: 500-step episodes want a longer horizon; Discrete(5) actions through an annealed straight-through estimator.
PRESSUREPLATE = dict(FAST, gamma=0.99, gumbel_estimator="straight_through", gumbel_temperature="lin_1.0_0.5")


@dataclass
class Experiment:
    """One comparison of the paper: an env, its metrics and the hyperparameters both algorithms get."""

    env_id: str
    metrics: list[str]
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    hyperparams: dict[str, Any] = field(default_factory=lambda: dict(FAST))
    timesteps: int = 300_000
    curve_episodes: int = 20
    #: For competitive tasks: the team whose policies are swapped in cross-play (the other team keeps
    #: the other algorithm's), as the paper's predator-prey table and Figure 5 do.
    crossplay_team: str | None = None
    #: When set, the learning curve's evaluations also keep the checkpoint with the largest value of
    #: this metric (SB3's ``best_model``); it is evaluated on the final evaluation's episodes too.
    best_metric: str | None = None


SPEAKER_LISTENER_METRICS = [
    "target_reached",
    "target_touched",
    "target_touched_ever",
    "target_nearest",
    "target_distance",
    "return",
]

#: The twin critics of TD3_OPTIONS in 2 x 128 networks.
WIDE_TWIN_CRITICS = {**TD3_OPTIONS["policy_kwargs"], "net_arch": [128, 128]}

#: Twin critics and delayed actors on the authors' relaxed moves (target smoothing does not apply
#: to them), in 2 x 128 networks; with the paper's batches of 1024 (``..._batch1024``), MADDPG's
#: YAML default for speaker-listener.
SIMPLEX_TD3_WIDE = {
    **FAST,
    "policy_delay": TD3_OPTIONS["policy_delay"],
    "policy_kwargs": {**WIDE_TWIN_CRITICS, "simplex_actions": True},
}

SPEAKER_LISTENER_SIMPLEX_TD3_WIDE = Experiment(
    "sb3_maddpg/SimpleSpeakerListener-v0",
    SPEAKER_LISTENER_METRICS,
    hyperparams=SIMPLEX_TD3_WIDE,
    curve_episodes=50,
    best_metric="target_touched",
)

ADVERSARY_METRICS = ["good_success", "adversary_success", "landmarks_covered", "return"]

EXPERIMENTS = {
    "speaker_listener": Experiment("sb3_maddpg/SimpleSpeakerListener-v0", SPEAKER_LISTENER_METRICS),
    "speaker_listener_td3": Experiment(
        "sb3_maddpg/SimpleSpeakerListener-v0",
        SPEAKER_LISTENER_METRICS,
        hyperparams=dict(FAST, **TD3_OPTIONS),
    ),
    "speaker_listener_td3_wide": Experiment(
        "sb3_maddpg/SimpleSpeakerListener-v0",
        SPEAKER_LISTENER_METRICS,
        hyperparams={**FAST, **TD3_OPTIONS, "policy_kwargs": WIDE_TWIN_CRITICS},
    ),
    "speaker_listener_simplex_td3_wide": SPEAKER_LISTENER_SIMPLEX_TD3_WIDE,
    # The same with Adam's step decayed linearly to 0 (rl-zoo3's "lin_1e-3"): a test of whether a
    # still final policy touches the target more often (it did not: docs/results.rst).
    "speaker_listener_simplex_td3_wide_decay": Experiment(
        "sb3_maddpg/SimpleSpeakerListener-v0",
        SPEAKER_LISTENER_METRICS,
        hyperparams={**SIMPLEX_TD3_WIDE, "learning_rate": "lin_1e-3"},
    ),
    # The same with the paper's batches of 1024 transitions (MADDPG's YAML default): the final and
    # best touch rates rise on every seed compared (docs/results.rst).
    "speaker_listener_simplex_td3_wide_batch1024": replace(
        SPEAKER_LISTENER_SIMPLEX_TD3_WIDE, hyperparams={**SIMPLEX_TD3_WIDE, "batch_size": 1024}
    ),
    # The paper's released code acts on MPE's moves with the soft Gumbel-softmax vector, a mix of forces.
    "speaker_listener_simplex": Experiment(
        "sb3_maddpg/SimpleSpeakerListener-v0",
        SPEAKER_LISTENER_METRICS,
        hyperparams=dict(FAST, policy_kwargs={"simplex_actions": True}),
    ),
    "speaker_listener_discrete": Experiment(
        "sb3_maddpg/SimpleSpeakerListener-v0",
        SPEAKER_LISTENER_METRICS,
        env_kwargs=dict(continuous_actions=False),
        hyperparams=dict(FAST, gumbel_estimator="straight_through", gumbel_temperature=0.7),
    ),
    "spread": Experiment(
        "sb3_maddpg/SimpleSpread-v0", ["landmark_distance_mean", "collisions", "return"], env_kwargs=dict(N=3)
    ),
    "adversary": Experiment("sb3_maddpg/SimpleAdversary-v0", ADVERSARY_METRICS, crossplay_team="adversary"),
    "adversary_simplex_td3_wide": Experiment(
        "sb3_maddpg/SimpleAdversary-v0", ADVERSARY_METRICS, hyperparams=SIMPLEX_TD3_WIDE, crossplay_team="adversary"
    ),
    "tag": Experiment("sb3_maddpg/SimpleTag-v0", ["touches", "return"], crossplay_team="adversary"),
    "keep_away": Experiment(
        "sb3_maddpg/SimplePush-v0",
        ["agent_goal_distance_mean", "adversary_goal_distance_mean", "return"],
        crossplay_team="adversary",
    ),
    "crypto": Experiment("sb3_maddpg/SimpleCrypto-v0", ["bob_accuracy", "eve_accuracy", "return"]),
    "pressureplate_4p": Experiment(
        "sb3_maddpg/PressurePlate-linear-4p-v0",
        ["success", "episode_length", "furthest_room", "return"],
        hyperparams=PRESSUREPLATE,
        timesteps=100_000,
        curve_episodes=5,
    ),
    "pressureplate_timed": Experiment(
        "sb3_maddpg/PressurePlateTimed-v0",
        ["success", "episode_length", "doors_passed", "return"],
        hyperparams=PRESSUREPLATE,
        timesteps=100_000,
        curve_episodes=5,
    ),
}


def paper_hyperparams(experiment: Experiment) -> dict[str, Any]:
    """The paper's settings (an update every 100 steps, batch 1024, lr 1e-2, soft Gumbel-softmax at
    temperature 1) with the experiment's settings that neither preset fixes."""
    own = {k: v for k, v in experiment.hyperparams.items() if k not in FAST and k not in PAPER_HYPERPARAMS}
    # The experiment's policy keywords (TD3's n_critics) go on top of the paper's networks.
    policy_kwargs = {**PAPER_HYPERPARAMS["policy_kwargs"], **experiment.hyperparams.get("policy_kwargs", {})}
    return {**PAPER_HYPERPARAMS, **own, "policy_kwargs": policy_kwargs}


def run(
    name: str,
    experiment: Experiment,
    seeds: list[int],
    timesteps: int,
    eval_every: int,
    out: pathlib.Path,
    algos: list[str] | None = None,
):
    out.mkdir(parents=True, exist_ok=True)
    algos = algos or DEFAULT_ALGOS

    def make_env() -> gym.Env:
        return gym.make(experiment.env_id, **experiment.env_kwargs)

    random = evaluate_agents(RandomPolicy(make_env().action_space, 0), make_env(), 100, seed=10_000).summary()
    finals, curves, models, bests = [], [], {}, []
    for algo_name in algos:
        algo = ALGOS[algo_name]
        for seed in seeds:
            best_path = out / f"{algo_name.lower()}_seed{seed}_best.zip" if experiment.best_metric else None
            callback = MetricsEvalCallback(
                make_env,
                eval_freq=eval_every,
                n_episodes=experiment.curve_episodes,
                best_model_save_path=best_path,
                best_metric=experiment.best_metric or "return",
            )
            model = algo("MlpPolicy", make_env(), seed=seed, **experiment.hyperparams)
            start = time.process_time()
            model.learn(timesteps, callback=callback)
            cpu = time.process_time() - start
            final = evaluate_agents(model, make_env(), 100, seed=10_000).summary()
            models[algo_name, seed] = model
            model.save(out / f"{algo_name.lower()}_seed{seed}.zip")
            finals.append({"algo": algo_name, "seed": seed, "cpu_seconds": round(cpu, 1), **final})
            if best_path is not None:
                best = evaluate_agents(algo.load(best_path), make_env(), 100, seed=10_000).summary()
                selected = {f"selected_{experiment.best_metric}": callback.best[experiment.best_metric]}
                bests.append({"algo": algo_name, "seed": seed, "at": callback.best["timesteps"], **selected, **best})
            curves += [{"algo": algo_name, "seed": seed, **point} for point in callback.history]
            print(
                f"{name} {algo_name} seed {seed}: "
                + ", ".join(f"{m}={final[m]:.3f}" for m in experiment.metrics)
                + f" ({cpu:.0f} CPU s)",
                flush=True,
            )
    finals.append({"algo": "random", "seed": 0, "cpu_seconds": 0.0, **random})
    if experiment.crossplay_team is not None and len(algos) > 1:
        rows = crossplay(models, make_env, experiment.crossplay_team, seeds, algos)
        write_csv(out / "crossplay.csv", rows)
        write_csv(out / "crossplay_normalised.csv", normalised_rows(rows, experiment.crossplay_team, seeds))
    if bests:
        write_csv(out / "best.csv", bests)
    write_results(name, experiment, finals, curves, out)
    return finals


class TeamSwap:
    """Acts with ``team_model`` for the agents where ``in_team`` is true and with ``other_model`` for the rest."""

    def __init__(self, team_model: Any, other_model: Any, in_team: np.ndarray) -> None:
        self.team_model, self.other_model, self.in_team = team_model, other_model, in_team

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        team_action = self.team_model.predict(observation, state, episode_start, deterministic)[0]
        action = self.other_model.predict(observation, state, episode_start, deterministic)[0].copy()
        action[self.in_team] = team_action[self.in_team]
        return action, None


def crossplay(models: dict, make_env, team: str, seeds: list[int], algos: list[str]) -> list[dict]:
    """Each algorithm's ``team`` against each algorithm's other agents, per seed, on the same 100 episodes."""
    env = make_env()
    spec = env.unwrapped.agent_spec
    in_team = np.array([t == team for t in spec.teams])
    rows = []
    for seed in seeds:
        for team_algo in algos:
            for other_algo in algos:
                policy = TeamSwap(models[team_algo, seed], models[other_algo, seed], in_team)
                result = evaluate_agents(policy, env, 100, seed=10_000)
                returns = np.mean(result.agent_returns, axis=0)
                rows.append(
                    {
                        "seed": seed,
                        f"{team}_algo": team_algo,
                        "other_algo": other_algo,
                        f"{team}_return": float(returns[in_team].mean()),
                        "other_return": float(returns[~in_team].mean()),
                        **result.summary(),
                    }
                )
                print(f"crossplay seed {seed}: {team} {team_algo} vs {other_algo}: {rows[-1]}", flush=True)
    return rows


def normalised_scores(rows: list[dict], model_key: str, return_key: str) -> dict[str, float]:
    """The paper's Figure 5 score of each model in one role, from the cross-play rows of one seed.

    The role's return (``row[return_key]``) in each pairing is rescaled to [0, 1] between its
    worst and best pairing; a model's score (``row[model_key]``) is the mean over the opponents it
    faced.
    """
    returns = np.array([row[return_key] for row in rows], dtype=float)
    low, high = returns.min(), returns.max()
    scaled = (returns - low) / (high - low) if high > low else np.full(len(rows), 0.5)
    models = sorted({row[model_key] for row in rows})
    return {
        model: float(np.mean([v for v, row in zip(scaled, rows, strict=True) if row[model_key] == model]))
        for model in models
    }


def normalised_rows(rows: list[dict], team: str, seeds: list[int]) -> list[dict]:
    """Per seed and role, each algorithm's normalised score (see :func:`normalised_scores`)."""
    out = []
    for seed in seeds:
        of_seed = [row for row in rows if int(row["seed"]) == seed]
        for role, model_key in ((team, f"{team}_algo"), ("other", "other_algo")):
            for algo, score in normalised_scores(of_seed, model_key, f"{role}_return").items():
                out.append({"seed": seed, "role": role, "algo": algo, "normalised_score": score})
    return out


def write_csv(path: pathlib.Path, rows: list[dict]) -> None:
    keys = list(dict.fromkeys(k for row in rows for k in row))
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, keys)
        writer.writeheader()
        writer.writerows(rows)


#: Characters of a title line that fit the 6-inch plots at matplotlib's default title size.
TITLE_WIDTH = 55


def wrap_title(title: str, width: int = TITLE_WIDTH) -> str:
    """``title`` with each line broken at spaces to ``width`` characters, so no line is cut at the image's edge."""
    return "\n".join(textwrap.fill(line, width, break_on_hyphens=False) for line in title.split("\n"))


def plot(curves: list[dict], random: dict, metric: str, title: str, path: pathlib.Path) -> None:
    fig, ax = plt.subplots(figsize=(6, 4))
    for algo in dict.fromkeys(r["algo"] for r in curves):
        rows = [r for r in curves if r["algo"] == algo]
        steps = sorted({r["timesteps"] for r in rows})
        values = np.array([[r[metric] for r in rows if r["timesteps"] == s] for s in steps], dtype=float)
        ax.plot(steps, values.mean(1), label=algo)
        ax.fill_between(steps, values.min(1), values.max(1), alpha=0.2)
    if metric in random:
        ax.axhline(random[metric], color="grey", ls="--", label="random")
    ax.set(xlabel="env steps", ylabel=metric, title=wrap_title(title))
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def read_csv(path: pathlib.Path) -> list[dict]:
    """A CSV written by :func:`write_csv`, numbers as ints or floats (names such as ``algo`` stay strings)."""

    def number(value: str) -> int | float | str:
        if value.lstrip("-").isdigit():
            return int(value)
        try:
            return float(value)
        except ValueError:
            return value

    with path.open(newline="") as f:
        return [{k: number(v) for k, v in row.items()} for row in csv.DictReader(f)]


def merge(name: str, experiment: Experiment, runs: list[pathlib.Path], out: pathlib.Path) -> None:
    """Join the ``final.csv`` and ``curves.csv`` of several runs of one experiment and redraw its plots."""
    finals, curves, random = [], [], None
    for run_dir in runs:
        for row in read_csv(run_dir / "final.csv"):
            if row["algo"] == "random":
                random = random or row
            else:
                finals.append(row)
        curves += read_csv(run_dir / "curves.csv")
    keys = [(row["algo"], row["seed"]) for row in finals]
    if len(set(keys)) != len(keys):
        raise ValueError(f"The runs to merge repeat an (algorithm, seed) pair: {sorted(keys)}.")
    out.mkdir(parents=True, exist_ok=True)
    write_results(name, experiment, [*finals, *([random] if random else [])], curves, out)
    best_files = [run_dir / "best.csv" for run_dir in runs if (run_dir / "best.csv").exists()]
    if best_files:
        write_csv(out / "best.csv", [row for path in best_files for row in read_csv(path)])
    crossplay_files = [run_dir / "crossplay.csv" for run_dir in runs if (run_dir / "crossplay.csv").exists()]
    if experiment.crossplay_team is not None and crossplay_files:
        rows = [row for path in crossplay_files for row in read_csv(path)]
        seeds = sorted({int(row["seed"]) for row in rows})
        write_csv(out / "crossplay.csv", rows)
        write_csv(out / "crossplay_normalised.csv", normalised_rows(rows, experiment.crossplay_team, seeds))


def write_results(name: str, experiment: Experiment, finals: list[dict], curves: list[dict], out: pathlib.Path) -> None:
    """``final.csv``, ``curves.csv`` and a plot per metric the curves have (runs older than a metric lack it)."""
    write_csv(out / "final.csv", finals)
    write_csv(out / "curves.csv", curves)
    random = next((row for row in finals if row["algo"] == "random"), {})
    title = f"{name}\n{experiment.env_id} {experiment.env_kwargs or ''}".rstrip()
    for metric in [m for m in experiment.metrics if all(m in row for row in curves)]:
        plot(curves, random, metric, title, out / f"{metric}.png")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("experiment", nargs="?", choices=sorted(EXPERIMENTS))
    parser.add_argument("--list", action="store_true", help="list the experiments")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--timesteps", type=int, default=None, help="env steps per run (default: the experiment's)")
    parser.add_argument("--eval-every", type=int, default=10_000)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/reproduce"))
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--merge", type=pathlib.Path, nargs="+", help="run folders to join (see above)")
    parser.add_argument(
        "--algos", nargs="+", choices=list(ALGOS), default=DEFAULT_ALGOS, help="default: MADDPG and IDDPG"
    )
    parser.add_argument(
        "--preset", choices=["fast", "paper"], default="fast", help="fast: an update every 4 steps; paper: every 100"
    )
    args = parser.parse_args()
    if args.list or args.experiment is None:
        for name, experiment in EXPERIMENTS.items():
            print(f"{name:<28} {experiment.env_id} {experiment.env_kwargs} metrics={experiment.metrics}")
        return
    th.set_num_threads(args.threads)
    experiment = EXPERIMENTS[args.experiment]
    name = args.experiment
    if args.preset == "paper":
        experiment = Experiment(**{**vars(experiment), "hyperparams": paper_hyperparams(experiment)})
        name += "_paper"
    if args.merge:
        merge(name, experiment, args.merge, args.out / name)
        return
    timesteps = args.timesteps or experiment.timesteps
    run(name, experiment, args.seeds, timesteps, args.eval_every, args.out / name, args.algos)


if __name__ == "__main__":
    main()
