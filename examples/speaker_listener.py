"""The main job: MADDPG beside IDDPG on cooperative communication, with the paper's headline beside ours.

Trains MADDPG and IDDPG on ``sb3_maddpg/SimpleSpeakerListener-v0`` (the MADDPG paper's decisive task:
the listener only reaches the target if it uses the speaker's message) with their packaged YAML
entries, through the command line (``python -m sb3_maddpg.zoo train``, as ``sb3-maddpg train``), the
two side by side in processes of their own on one torch thread each. The entries differ only where
IDDPG lacks an option (MADDPG's team critic): 64 batched worlds, one update per vector step,
832,000 steps. Then it evaluates each final model on held-out episodes (reset seeds 10,000 on, which
no training env saw) under its run's ``VecNormalize`` statistics (``vecnormalize.json``), beside a
random policy on the same episodes, and prints a table with the paper's figures beside ours (Lowe et
al. 2017, "Multi-Agent Actor-Critic for Mixed Cooperative-Competitive Environments": the listener
reaches the target in 84 % of episodes with MADDPG, in 32 % with DDPG). It writes, under ``--out``,
``learning_curve.png`` (the runs' evaluations during training), ``maddpg_episode.gif`` (the first
held-out episode) and ``results.json``.

    python examples/speaker_listener.py                         # the YAML budgets: 7 minutes on 2 cores
    python examples/speaker_listener.py --quick                 # 320,000 steps each: under 3 minutes
    python examples/speaker_listener.py --timesteps 400000      # another budget
    python examples/speaker_listener.py --params batch_size:256 # rl-zoo3 -params over both entries
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import time
from typing import Any

import gymnasium as gym
import matplotlib
import numpy as np
import torch as th
import yaml
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import sb3_maddpg  # noqa: F401  (registers the env ids)
from sb3_maddpg.common.evaluation import RandomPolicy, evaluate_agents
from sb3_maddpg.common.persistence.normalization import read_vec_normalize
from sb3_maddpg.envs.rendering import save_gif
from sb3_maddpg.zoo.cli import dashed_env_name
from sb3_maddpg.zoo.registration import ZOO_ALGOS, hyperparams_file

matplotlib.use("Agg")
import matplotlib.pyplot as plt

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))
from time_to_headline import matmul_gflops  # the machine's speed, measured as the benchmarks measure it

ENV_ID = "sb3_maddpg/SimpleSpeakerListener-v0"
ALGOS = ("maddpg", "iddpg")
NAMES = {"maddpg": "MADDPG", "iddpg": "IDDPG"}
#: The MADDPG paper's cooperative-communication figures (Lowe et al. 2017, after 25,000 episodes): how
#: often the listener reaches the target, and its distance to it; its independent baseline is DDPG.
PAPER = {"maddpg": ("MADDPG", 0.84, 0.133), "iddpg": ("DDPG", 0.32, 0.456)}
#: ``--quick``: about 5,000 updates of each entry instead of 13,000 (under 3 minutes on 2 cores).
QUICK_TIMESTEPS = 320_000


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The demo's options, checked (:param argv: the arguments, by default ``sys.argv[1:]``)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    budget = parser.add_mutually_exclusive_group()
    budget.add_argument("--timesteps", type=int, help="env steps per algorithm (default: the YAML entries')")
    budget.add_argument("--quick", action="store_true", help=f"{QUICK_TIMESTEPS:,} steps per algorithm")
    parser.add_argument("--seed", type=int, default=0, help="training seed (its 64 worlds reset with seed to seed+63)")
    parser.add_argument("--eval-episodes", type=int, default=200, help="held-out episodes per policy (>= 100)")
    parser.add_argument("--episode-seed", type=int, default=10_000, help="reset seed of the first held-out episode")
    parser.add_argument("--curve-points", type=int, default=10, help="evaluations during training (learning curve)")
    parser.add_argument("--curve-episodes", type=int, default=50, help="episodes of each of them")
    parser.add_argument("--jobs", type=int, default=2, help="trainings at a time (2: side by side)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per training (1 is fastest here)")
    parser.add_argument("--params", nargs="*", default=[], help="rl-zoo3 -params over both entries, key:value")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/speaker_listener"))
    args = parser.parse_args(argv)
    if args.quick:
        args.timesteps = QUICK_TIMESTEPS
    for name in ("timesteps", "curve_points", "curve_episodes", "jobs", "threads"):
        value = getattr(args, name)
        if value is not None and value < 1:
            parser.error(f"--{name.replace('_', '-')} must be at least 1, not {value}")
    if args.eval_episodes < 100:
        parser.error(f"--eval-episodes must be at least 100 (the paper's figures are rates), not {args.eval_episodes}")
    if args.seed < 0:
        parser.error(f"--seed must be 0 or more, not {args.seed}")
    n_envs = max(int(entry(algo).get("n_envs", 1)) for algo in ALGOS)
    if args.seed + n_envs > args.episode_seed:
        parser.error(
            f"--seed {args.seed} resets the training worlds with seeds up to {args.seed + n_envs - 1}, which reach "
            f"the held-out episodes from --episode-seed {args.episode_seed}: raise --episode-seed"
        )
    return args


def entry(algo: str) -> dict[str, Any]:
    """The packaged YAML entry of ``algo`` for the task (what ``sb3-maddpg train`` reads)."""
    return yaml.safe_load(hyperparams_file(algo).read_text())[ENV_ID]


def run_folder(out: pathlib.Path, algo: str) -> pathlib.Path:
    """rl-zoo3's folder of the algorithm's run (the demo removes earlier runs first, so it is ``_1``)."""
    return out / algo / "logs" / algo / f"{dashed_env_name(ENV_ID)}_1"


def train_command(algo: str, args: argparse.Namespace, budget: int) -> list[str]:
    """``sb3-maddpg train`` of the entry, with ``--curve-points`` evaluations on the way (task metrics)."""
    command = [sys.executable, "-m", "sb3_maddpg.zoo", "train", "--algo", algo, "--env", ENV_ID]
    command += ["--seed", str(args.seed), "--num-threads", str(args.threads), "-f", str(args.out / algo / "logs")]
    command += ["--log-interval", "-1", "--eval-freq", str(max(budget // args.curve_points, 1))]
    command += ["--eval-episodes", str(args.curve_episodes)]
    command += ["-n", str(args.timesteps)] if args.timesteps is not None else []
    return [*command, *(["-params", *args.params] if args.params else [])]


def progress(log: pathlib.Path) -> int:
    """The env steps of the run's latest evaluation, from its log (0 before the first)."""
    steps = re.findall(r"num_timesteps=(\d+)", log.read_text(errors="replace")) if log.exists() else []
    return int(steps[-1]) if steps else 0


def train_all(args: argparse.Namespace, budget: int) -> dict[str, dict[str, float]]:
    """Train the algorithms, ``--jobs`` at a time, each in a process of its own: their wall and CPU seconds."""
    env = {**os.environ, "OMP_NUM_THREADS": str(args.threads), "MKL_NUM_THREADS": str(args.threads)}
    pending, running, times = list(ALGOS), {}, {}
    while pending or running:
        while pending and len(running) < args.jobs:
            algo = pending.pop(0)
            shutil.rmtree(args.out / algo, ignore_errors=True)  # a fresh run, in rl-zoo3's folder `_1`
            (args.out / algo).mkdir(parents=True)
            log = args.out / algo / "train.log"
            with log.open("w") as file:
                process = subprocess.Popen(
                    train_command(algo, args, budget), stdout=file, stderr=subprocess.STDOUT, env=env
                )
            running[process.pid] = (algo, time.perf_counter(), log)
            print(f"Training {NAMES[algo]} ({budget:,} steps; log: {log})", flush=True)
        pid, status = 0, 0
        while pid == 0:  # a progress line every 30 s until a run ends
            for _ in range(30):
                pid, status, usage = os.wait4(-1, os.WNOHANG)
                if pid:
                    break
                time.sleep(1)
            else:
                line = ", ".join(f"{NAMES[a]} {progress(log):,}" for a, _, log in running.values())
                print(f"  steps at the latest evaluation: {line}", flush=True)
        algo, start, log = running.pop(pid)
        if os.waitstatus_to_exitcode(status) != 0:
            for other in running:
                os.kill(other, 15)
            raise SystemExit(f"Training {NAMES[algo]} failed: see {log}")
        times[algo] = {"wall_s": time.perf_counter() - start, "cpu_s": usage.ru_utime + usage.ru_stime}
        print(f"{NAMES[algo]} trained in {times[algo]['wall_s']:.0f} s ({times[algo]['cpu_s']:.0f} CPU s)", flush=True)
    return times


def load_run(algo: str, args: argparse.Namespace, env: gym.Env) -> tuple[Any, VecNormalize | None]:
    """The run's final model, and its final ``VecNormalize`` statistics around ``env`` (``None`` without)."""
    folder = run_folder(args.out, algo)
    model = ZOO_ALGOS[algo].load(folder / f"{dashed_env_name(ENV_ID)}.zip", device="cpu")
    statistics = folder / dashed_env_name(ENV_ID) / "vecnormalize.json"
    vec_normalize = read_vec_normalize(statistics, DummyVecEnv([lambda: env])) if statistics.exists() else None
    return model, vec_normalize


def curve(algo: str, args: argparse.Namespace) -> dict[str, list[float]]:
    """The run's evaluations during training (``evaluations.npz``): steps, touch rate and distance."""
    with np.load(run_folder(args.out, algo) / "evaluations.npz") as data:
        return {
            "timesteps": data["timesteps"].astype(int).tolist(),
            "target_touched": data["target_touched"].mean(axis=1).tolist(),
            "target_distance": data["target_distance"].mean(axis=1).tolist(),
        }


def plot(curves: dict[str, dict], random: dict[str, float], args: argparse.Namespace, path: pathlib.Path) -> None:
    """The learning curves beside the random policy and the paper's figures, titled and labelled in the image."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    for i, (algo, history) in enumerate(curves.items()):
        color = f"C{i}"
        axes[0].plot(history["timesteps"], history["target_touched"], marker="o", color=color, label=NAMES[algo])
        axes[1].plot(history["timesteps"], history["target_distance"], marker="o", color=color, label=NAMES[algo])
        name, reach, distance = PAPER[algo]
        axes[0].axhline(reach, color=color, ls=":", label=f"paper's {name} (reaches)")
        axes[1].axhline(distance, color=color, ls=":", label=f"paper's {name}")
    axes[0].axhline(random["target_touched"], color="grey", ls="--", label="random")
    axes[1].axhline(random["target_distance"], color="grey", ls="--", label="random")
    axes[0].set(title="Listener touches the target (last step)", ylabel="fraction of episodes", ylim=(-0.02, 1.02))
    axes[1].set(title="Listener's distance to the target (last step)", ylabel="distance")
    for ax in axes:
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    fig.suptitle(
        f"Cooperative communication ({ENV_ID}), the YAML entries, seed {args.seed}: "
        f"{args.curve_episodes} evaluation episodes per point"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def record_episode(model: Any, vec_normalize: VecNormalize | None, episode_seed: int, path: pathlib.Path) -> None:
    """A GIF of one episode (reset seed ``episode_seed``), the model acting on normalised observations."""
    env = gym.make(ENV_ID, render_mode="rgb_array")
    obs, _ = env.reset(seed=episode_seed)
    frames, done = [env.render()], False
    while not done:
        policy_obs = obs if vec_normalize is None else vec_normalize.normalize_obs(obs)
        action, _ = model.predict(policy_obs, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(action)
        frames.append(env.render())
        done = terminated or truncated
    save_gif([frame[::2, ::2] for frame in frames], path, fps=8)
    env.close()


def table(results: dict[str, dict], runs: dict[str, dict], args: argparse.Namespace) -> str:
    """Ours beside the paper's: how often the listener touches and reaches the target at the last step, its
    distance to the target, and the mean return; then each run's steps, updates and times."""
    lines = [
        f"{ENV_ID}, {args.eval_episodes} held-out episodes (25 steps), deterministic policies",
        f"{'policy':<8} {'ours: touches':>13} {'reaches':>8} {'distance':>9} {'return':>8}   "
        f"{'paper: reaches':>14} {'distance':>9}",
    ]
    for name, summary in results.items():
        paper = f"{PAPER[name][1]:>14.1%} {PAPER[name][2]:>9.3f}" if name in PAPER else f"{'-':>14} {'-':>9}"
        lines.append(
            f"{NAMES.get(name, name):<8} {summary['target_touched']:>13.1%} {summary['target_reached']:>8.1%} "
            f"{summary['target_distance']:>9.3f} {summary['return']:>8.2f}   {paper}"
        )
    lines.append("(the paper's independent baseline is DDPG; touches: the discs touch; reaches: within 0.04)")
    for name, run in runs.items():
        lines.append(
            f"{NAMES[name]}: {run['steps']:,} steps, {run['updates']:,} updates, "
            f"{run['wall_s']:.0f} s wall, {run['cpu_s']:.0f} CPU s"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Train, evaluate, print the table, and write the figures (:param argv: the command-line arguments)."""
    args = parse_args(argv)
    th.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    gflops = matmul_gflops(1, blocks=5)
    print(f"This machine: {gflops['median']} GFLOP/s (float32 matmul 1024x256 by 256x256, one thread)", flush=True)
    budget = args.timesteps or max(int(entry(algo)["n_timesteps"]) for algo in ALGOS)
    runs = train_all(args, budget)

    env = gym.make(ENV_ID)
    results, curves, models = {}, {}, {}
    for algo in ALGOS:
        model, vec_normalize = load_run(algo, args, env)
        summary = evaluate_agents(model, env, args.eval_episodes, seed=args.episode_seed, vec_normalize=vec_normalize)
        results[algo] = summary.summary()
        runs[algo].update(steps=model.num_timesteps, updates=model._n_updates)
        curves[algo], models[algo] = curve(algo, args), (model, vec_normalize)
    random = RandomPolicy(env.action_space, seed=args.seed)
    results["random"] = evaluate_agents(random, env, args.eval_episodes, seed=args.episode_seed).summary()

    print()
    print(table(results, runs, args))
    plot(curves, results["random"], args, args.out / "learning_curve.png")
    record_episode(*models["maddpg"], args.episode_seed, args.out / "maddpg_episode.gif")
    total = time.perf_counter() - start
    record = {"results": results, "runs": runs, "curves": curves, "matmul_gflops": gflops, "wall_s": total}
    record["command_line"] = {"timesteps": args.timesteps, "seed": args.seed, "params": args.params}
    (args.out / "results.json").write_text(json.dumps(record, indent=2))
    print(f"\nWrote {args.out / 'learning_curve.png'}, {args.out / 'maddpg_episode.gif'} and results.json")
    print(f"The demo's wall time (the install not included): {total:.0f} s")


if __name__ == "__main__":
    main()
