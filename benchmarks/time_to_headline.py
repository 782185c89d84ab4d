"""Time to the paper's headline: speaker-listener on batched worlds, trained from the command line.

The MADDPG paper's headline (Lowe et al., 2017, cooperative communication): the listener reaches
the target in about 80 % of the episodes. This runs ``sb3-maddpg train --algo maddpg --env
sb3_maddpg/SimpleSpeakerListener-v0 --seed S`` (the id's YAML entry: 64 batched worlds, one
update per vector step, a team critic; ``--preset batched`` puts that preset over it) for each
seed, ``--parallel`` at a time with ``--threads`` torch threads each, and measures each run's
wall time (the whole command: start-up, training, saving) and CPU time (its process's user and
system time). Then it evaluates each final model (``logs/.../<env>.zip``, not a selected
checkpoint) on held-out episodes (reset seeds 10,000 on, which no training run or tuning run
saw; under the entry's ``VecNormalize``, with the run's final statistics, read from its
``vecnormalize.json``) and prints one row per seed and the mean: steps, updates, wall and CPU seconds, and the
touch rate (the listener's disc touching the target's at the last step: docs/results/notes/
speaker_listener.rst).

    python benchmarks/time_to_headline.py --seeds 0 1 2 3 --parallel 1 --threads 2

Before the runs it measures the machine (a float32 matrix product of the update's largest size, on
one thread and on ``--threads``): machines of one kind differ by two times and more, so a wall time
means little without it. Files: ``--out/final.csv`` (one row per seed), ``--out/runs.json`` (the
times; ``--evaluate-only`` evaluates those runs again), ``--out/machine.json`` (that speed) and the
training logs under ``--out/logs``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import pathlib
import statistics
import subprocess
import sys
import time

import gymnasium as gym
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_maddpg  # noqa: F401
from sb3_maddpg import MADDPG
from sb3_maddpg.common.evaluation import evaluate_agents
from sb3_maddpg.common.persistence.normalization import read_vec_normalize

ENV_ID = "sb3_maddpg/SimpleSpeakerListener-v0"
METRICS = ["target_touched", "target_reached", "target_nearest", "target_distance", "return"]


def train_command(
    seed: int, threads: int, log_folder: pathlib.Path, params: list[str], preset: str | None
) -> list[str]:
    cli = pathlib.Path(sys.executable).with_name("sb3-maddpg")
    options = ["--seed", str(seed), "--num-threads", str(threads), "-f", str(log_folder), "--log-interval", "-1"]
    preset_option = ["--preset", preset] if preset else []
    command = [str(cli), "train", "--algo", "maddpg", "--env", ENV_ID, *preset_option, *options]
    return [*command, *(["-params", *params] if params else [])]


def matmul_gflops(threads: int, blocks: int = 15) -> dict[str, float]:
    """The machine's speed at the update's largest product, float32 1024 x 256 by 256 x 256, on ``threads``
    torch threads: the median and range of ``blocks`` blocks of 100 products (machines of one kind differ
    by 2x and more, and one machine swings within seconds)."""
    previous = th.get_num_threads()
    th.set_num_threads(threads)
    a, b = th.randn(1024, 256), th.randn(256, 256)
    rates = []
    for _ in range(blocks):
        start = time.perf_counter()
        for _ in range(100):
            a @ b
        rates.append(2 * 1024 * 256 * 256 * 100 / (time.perf_counter() - start) / 1e9)
    th.set_num_threads(previous)
    return {"median": round(statistics.median(rates), 1), "min": round(min(rates), 1), "max": round(max(rates), 1)}


def run_seeds(
    seeds: list[int], threads: int, parallel: int, out: pathlib.Path, params: list[str], preset: str | None
) -> dict[int, dict]:
    """Each seed's command, ``parallel`` at a time: its wall seconds and its own CPU seconds (``wait4``)."""
    pending, running, runs = list(seeds), {}, {}
    while pending or running:
        while pending and len(running) < parallel:
            seed = pending.pop(0)
            log = open(out / f"train_seed{seed}.log", "w")  # noqa: SIM115  (closed when the run ends)
            command = train_command(seed, threads, out / "logs" / f"seed{seed}", params, preset)
            process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
            running[process.pid] = (seed, time.perf_counter(), log)
        pid, status, usage = os.wait4(-1, 0)
        seed, start, log = running.pop(pid)
        log.close()
        if os.waitstatus_to_exitcode(status) != 0:
            raise RuntimeError(f"seed {seed} failed: see {out / f'train_seed{seed}.log'}")
        wall, cpu = time.perf_counter() - start, usage.ru_utime + usage.ru_stime
        runs[seed] = {"wall_s": round(wall, 1), "cpu_s": round(cpu, 1)}
        print(f"seed {seed}: {runs[seed]}", flush=True)
        (out / "runs.json").write_text(json.dumps(runs))
    return runs


def evaluate(seed: int, out: pathlib.Path, episodes: int, first_episode_seed: int) -> dict:
    name = ENV_ID.replace("/", "-")  # rl-zoo3's folder and file name of the final model
    path = out / "logs" / f"seed{seed}" / "maddpg" / f"{name}_1" / f"{name}.zip"
    model = MADDPG.load(path, device="cpu")
    # An entry under rl-zoo3's `normalize`: act on observations normalised with the run's final statistics.
    statistics_file = path.parent / name / "vecnormalize.json"
    env = gym.make(ENV_ID)
    vec_normalize = (
        read_vec_normalize(statistics_file, DummyVecEnv([lambda: env])) if statistics_file.exists() else None
    )
    result = evaluate_agents(model, env, episodes, seed=first_episode_seed, vec_normalize=vec_normalize)
    summary = result.summary()
    return {"steps": model.num_timesteps, "updates": model._n_updates, **{m: summary[m] for m in METRICS}}


def show(value: object) -> str:
    return f"{value:.3f}" if isinstance(value, float) else str(value)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--threads", type=int, default=1, help="torch threads of each run")
    parser.add_argument("--parallel", type=int, default=2, help="runs at a time")
    parser.add_argument("--episodes", type=int, default=200, help="held-out evaluation episodes per model")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/time_to_headline"))
    parser.add_argument(
        "--episode-seed", type=int, default=10_000, help="reset seed of the first evaluation episode (tuning: 100000)"
    )
    parser.add_argument("--params", nargs="*", default=[], help="rl-zoo3 -params overrides, such as policy_delay:1")
    parser.add_argument("--preset", default=None, help="a preset of maddpg.yml over the id's entry, such as batched")
    parser.add_argument("--evaluate-only", action="store_true", help="evaluate the runs of --out (its runs.json) again")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.evaluate_only:
        runs = {int(seed): run for seed, run in json.loads((args.out / "runs.json").read_text()).items()}
    else:
        machine = {f"matmul_gflops_{n}_threads": matmul_gflops(n) for n in sorted({1, args.threads})}
        print(f"machine: {machine}", flush=True)
        (args.out / "machine.json").write_text(json.dumps(machine))
        runs = run_seeds(args.seeds, args.threads, args.parallel, args.out, args.params, args.preset)
    rows = [{"seed": s, **runs[s], **evaluate(s, args.out, args.episodes, args.episode_seed)} for s in args.seeds]
    with open(args.out / "final.csv", "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    for row in rows:
        print(", ".join(f"{key}={show(value)}" for key, value in row.items()))
    mean = {key: sum(row[key] for row in rows) / len(rows) for key in rows[0] if key != "seed"}
    print("mean: " + ", ".join(f"{key}={value:.3f}" for key, value in mean.items()))


if __name__ == "__main__":
    main()
