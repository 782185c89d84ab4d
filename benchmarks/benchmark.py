"""The benchmark: a grid of (algorithm, env id, seed), trained as ``sb3-maddpg train`` trains them, in one tidy table.

    python benchmarks/benchmark.py --jobs 2                               # 6 MPE tasks x 3 algorithms x 5 seeds
    python benchmarks/benchmark.py --algos maddpg iddpg --envs sb3_maddpg/SimpleSpread-v0 --seeds 0 1 \\
        -n 300 --episodes 10 --params learning_starts:100                 # a smoke test: seconds
    python benchmarks/benchmark_stats.py results/benchmark/benchmark.csv  # the statistics and figures

Each run is ``python -m sb3_maddpg.zoo train --algo A --env E --seed S`` (the packaged YAML entry
of the algorithm for the id; ``-n`` and ``--params`` go over it for smoke tests) in a process of
its own on ``--threads`` torch threads, ``--jobs`` at a time, with its wall time (the whole
command: start-up, training, saving) and CPU time (the process's own user and system time). Then
``benchmark_evaluate.py`` evaluates its **final** model on ``--episodes`` held-out episodes (reset
seeds ``--episode-seed`` on: no training run's env was seeded there) with the task's metrics, under
the run's final ``VecNormalize`` statistics where the entry normalises; a random policy faces the
same episodes once per task (``algorithm`` ``random``, seed 0). Before the runs it measures the
machine (a float32 matmul of the update's size on one thread, ``time_to_headline.matmul_gflops``),
since machines of one kind differ by two times and more.

After the runs, the competitive tasks (keep-away, physical deception, predator-prey, covert
communication: ``CROSSPLAY_TEAMS``) get a cross-play, since self-play (one algorithm's adversaries
against its own good agents) cannot show the MADDPG paper's effect (Figure 5, Tables 3 and 4): for
each task and seed, every ordered pair ``(X, Y)`` of the algorithms with a finished run there (self-play
included) puts ``X``'s final model on the task's cross-play team (the adversaries; Eve in covert
communication) and ``Y``'s on the other agents, on the same held-out episodes, with the same metrics
and each role's mean agent return (``team_return``, ``other_return``). Each model sees observations
normalised with its own run's final ``VecNormalize`` statistics (``benchmark_crossplay.py``: one
process per task and seed, ``--jobs`` at a time, a progress line per pairing).

Files under ``--out`` (default ``results/benchmark``):

- ``runs/<algo>/<env>/seed<S>/``: the run's ``logs/`` (rl-zoo3's ``-f`` folder), ``train.log``,
  ``train.json`` (its times, written when training ended), ``evaluation.json``, ``curves.csv``,
  and ``result.json``, written last and atomically: a run counts as finished only when it exists.
  A second invocation skips finished runs and redoes the others (a killed benchmark continues:
  a run killed in training starts again, one killed in evaluation is evaluated again);
- ``benchmark.csv``: one row per run and metric: ``algorithm, env_id, seed, metric, value, steps,
  updates, wall_s, cpu_s, matmul_gflops, episodes`` (every finished run under ``--out``);
- ``curves.csv``: the learning curves, one row per run, source, step and metric (``source``
  ``monitor``: training episodes, binned; ``eval``: rl-zoo3's ``--eval-freq`` evaluations);
- ``machine.json``: the matmul speed of this invocation (each run's row keeps the speed measured
  by the invocation that ran it);
- ``crossplay/<env>/seed<S>/<X>-vs-<Y>.json``: a pairing's metrics with the SHA-256 of both models,
  written atomically as it finishes; a second invocation skips a pairing whose file is complete, made
  for the same ``--episodes`` and ``--episode-seed``, and of the runs' current models (a run trained
  again gets its pairings evaluated again);
- ``crossplay.csv``: one row per pairing and metric: ``env_id, seed, team, team_algorithm,
  other_algorithm, metric, value, episodes`` (``team``: the cross-play team, acted by ``team_algorithm``;
  the other agents by ``other_algorithm``). It is a table of its own, so that ``benchmark.csv`` keeps
  one row per run and metric; ``benchmark_stats.py`` reads it from beside ``benchmark.csv``.

A finished run made with other settings (``-n``, ``--params``, episodes...) is an error, not a
silent mix: use another ``--out``, or delete the run's folder to redo it.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import pathlib
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass

import gymnasium as gym
import pandas as pd
import yaml
from _common import dashed, write_text_atomically
from benchmark_crossplay import file_digest, pairing_file
from benchmark_evaluate import model_path
from time_to_headline import matmul_gflops

import sb3_maddpg  # noqa: F401  (registers the env ids)
from sb3_maddpg.zoo.registration import ZOO_ALGOS, hyperparams_file

HERE = pathlib.Path(__file__).resolve().parent
MPE_IDS = [
    f"sb3_maddpg/{name}-v0"
    for name in ("SimpleSpeakerListener", "SimpleSpread", "SimplePush", "SimpleAdversary", "SimpleTag", "SimpleCrypto")
]
COLUMNS = ["algorithm", "env_id", "seed", "metric", "value", "steps", "updates", "wall_s", "cpu_s", "matmul_gflops"]
CURVE_COLUMNS = ["algorithm", "env_id", "seed", "source", "steps", "metric", "value"]
CROSSPLAY_COLUMNS = ["env_id", "seed", "team", "team_algorithm", "other_algorithm", "metric", "value", "episodes"]
#: The competitive tasks' cross-play team (``agent_spec.teams``): its agents act with one algorithm's model, the
#: others with another's, as in the MADDPG paper's Figure 5 and Tables 3 and 4. Keep-away, physical deception and
#: predator-prey: the adversaries; covert communication: Eve (against Alice and Bob).
CROSSPLAY_TEAMS = {
    "sb3_maddpg/SimplePush-v0": "adversary",
    "sb3_maddpg/SimpleAdversary-v0": "adversary",
    "sb3_maddpg/SimpleTag-v0": "adversary",
    "sb3_maddpg/SimpleCrypto-v0": "eve",
}
#: The settings that change what a run computes: a finished run is reused only under the same ones.
SETTINGS = ("n_timesteps", "params", "episodes", "episode_seed", "eval_freq", "eval_episodes", "curve_points")


@dataclass(frozen=True)
class Run:
    """One cell of the grid: ``algo`` is a key of ``ZOO_ALGOS``, or ``"random"``."""

    algo: str
    env_id: str
    seed: int

    def folder(self, out: pathlib.Path) -> pathlib.Path:
        return out / "runs" / self.algo / dashed(self.env_id) / f"seed{self.seed}"

    def __str__(self) -> str:
        return f"{self.algo} {self.env_id} seed {self.seed}"


def check_grid(algos: list[str], env_ids: list[str], seeds: list[int], episode_seed: int, episodes: int) -> None:
    """Stop before any run starts when an algorithm, id or YAML entry is missing, or a seed reaches the held-out
    episodes (a run's envs reset with seeds ``S`` to ``S + n_envs``)."""
    unknown = [algo for algo in algos if algo not in ZOO_ALGOS]
    if unknown:
        raise SystemExit(f"Unknown --algos {unknown}: choose from {sorted(ZOO_ALGOS)}.")
    unregistered = [env_id for env_id in env_ids if env_id not in gym.registry]
    if unregistered:
        raise SystemExit(f"Unregistered --envs {unregistered}: ids such as {MPE_IDS[0]} (see README.md).")
    for algo in algos:
        entries = yaml.safe_load(hyperparams_file(algo).read_text())
        for env_id in env_ids:
            if env_id not in entries:
                raise SystemExit(f"{hyperparams_file(algo)} has no entry for {env_id}: add one, or leave it out.")
            n_envs = int(entries[env_id].get("n_envs", 1))
            if max(seeds) + n_envs >= episode_seed and min(seeds) < episode_seed + episodes:
                raise SystemExit(
                    f"{algo} on {env_id} seeds its {n_envs} training envs {min(seeds)} to {max(seeds) + n_envs}, "
                    f"which reach the held-out episodes from --episode-seed {episode_seed}: raise --episode-seed."
                )


def finished(run: Run, out: pathlib.Path, settings: dict) -> bool:
    """Whether ``run``'s ``result.json`` exists, complete; one made with other settings stops the benchmark."""
    path = run.folder(out) / "result.json"
    try:
        result = json.loads(path.read_text())
    except FileNotFoundError:
        return False
    except json.JSONDecodeError:
        print(f"{path} is not a complete result (copied by hand?): redoing {run}", flush=True)
        return False
    if result.get("settings") != settings:
        raise SystemExit(
            f"{path} was made with the settings {result.get('settings')}, not {settings}: "
            f"pass another --out, or delete {run.folder(out)} to redo that run."
        )
    return True


def measured(command: list[str], log: pathlib.Path, threads: int) -> tuple[int, float, float]:
    """Run ``command`` (output to ``log``): its exit code, wall seconds and own CPU seconds (``wait4``)."""
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    with log.open("w") as file:
        start = time.perf_counter()
        process = subprocess.Popen(command, stdout=file, stderr=subprocess.STDOUT, env=env)
        _, status, usage = os.wait4(process.pid, 0)
        process.returncode = os.waitstatus_to_exitcode(status)
    return process.returncode, time.perf_counter() - start, usage.ru_utime + usage.ru_stime


def train_command(run: Run, options: argparse.Namespace, log_folder: pathlib.Path) -> list[str]:
    """``sb3-maddpg train`` for the run, with the entry's settings and the overrides of ``options``."""
    command = [sys.executable, "-m", "sb3_maddpg.zoo", "train", "--algo", run.algo, "--env", run.env_id]
    command += ["--seed", str(run.seed), "-f", str(log_folder), "--log-interval", "-1"]
    command += ["--num-threads", str(options.threads)]
    for flag, value in (("-n", options.n_timesteps), ("--eval-freq", options.eval_freq)):
        command += [flag, str(value)] if value is not None else []
    command += ["--eval-episodes", str(options.eval_episodes)] if options.eval_episodes is not None else []
    return [*command, *(["-params", *options.params] if options.params else [])]


def train(run: Run, options: argparse.Namespace, folder: pathlib.Path, gflops: float) -> dict:
    """Train the run from scratch (whatever a killed attempt left is removed) and write ``train.json``."""
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    command = train_command(run, options, folder / "logs")
    code, wall, cpu = measured(command, folder / "train.log", options.threads)
    if code != 0:
        raise RuntimeError(f"training exited with {code}: see {folder / 'train.log'}")
    times = {"wall_s": round(wall, 1), "cpu_s": round(cpu, 1), "matmul_gflops": gflops, "threads": options.threads}
    times["command"] = command
    write_text_atomically(folder / "train.json", json.dumps(times, indent=1))
    return times


def do_run(run: Run, options: argparse.Namespace, settings: dict, gflops: float) -> dict:
    """Train (unless ``train.json`` says it was), evaluate, and write ``result.json``: the run's row data."""
    folder = run.folder(options.out)
    if run.algo == "random":
        folder.mkdir(parents=True, exist_ok=True)
        times = {"wall_s": 0.0, "cpu_s": 0.0, "matmul_gflops": gflops}
    elif (folder / "train.json").exists():
        times = json.loads((folder / "train.json").read_text())
    else:
        times = train(run, options, folder, gflops)
    command = [sys.executable, str(HERE / "benchmark_evaluate.py"), str(folder), "--algo", run.algo]
    command += ["--env", run.env_id, "--episodes", str(options.episodes), "--episode-seed", str(options.episode_seed)]
    command += ["--curve-points", str(options.curve_points), "--algo-of-env", options.algos[0]]
    command += ["--threads", str(options.threads)]
    code, _, _ = measured(command, folder / "evaluate.log", options.threads)
    if code != 0:
        raise RuntimeError(f"evaluation exited with {code}: see {folder / 'evaluate.log'}")
    evaluation = json.loads((folder / "evaluation.json").read_text())
    result = {"algorithm": run.algo, "env_id": run.env_id, "seed": run.seed, "settings": settings}
    result.update({**times, **evaluation, "episodes": options.episodes})
    if run.algo != "random":  # names the model where the folder is kept without it (the docs')
        result["model_sha256"] = file_digest(model_path(folder, run.algo, run.env_id))
    write_text_atomically(folder / "result.json", json.dumps(result, indent=1))
    return result


@dataclass(frozen=True)
class Pairing:
    """One cross-play evaluation: ``team_algo``'s model acts the task's cross-play team, ``other_algo``'s the
    other agents (the same algorithm twice: self-play), both from the runs of ``seed``."""

    env_id: str
    seed: int
    team_algo: str
    other_algo: str

    def folder(self, out: pathlib.Path) -> pathlib.Path:
        return out / "crossplay" / dashed(self.env_id) / f"seed{self.seed}"

    def path(self, out: pathlib.Path) -> pathlib.Path:
        return pairing_file(self.folder(out), self.team_algo, self.other_algo)

    def __str__(self) -> str:
        team = CROSSPLAY_TEAMS[self.env_id]
        return f"{self.env_id} seed {self.seed}: {team} {self.team_algo} vs others {self.other_algo}"


def model_digests(runs: list[Run], out: pathlib.Path) -> dict[Run, str | None]:
    """The SHA-256 of each finished run's final model (of the runs given): of the file, kept in the run's
    ``result.json`` too, so that a run folder copied without its model (the docs keep no models) still
    names it; ``None`` where neither is there."""
    digests = {}
    for run in runs:
        result_path = run.folder(out) / "result.json"
        if not result_path.exists():
            continue
        result = json.loads(result_path.read_text())
        model = model_path(run.folder(out), run.algo, run.env_id)
        if model.exists() and result.get("model_sha256") is None:
            result["model_sha256"] = file_digest(model)
            write_text_atomically(result_path, json.dumps(result, indent=1))
        digests[run] = result.get("model_sha256")
    return digests


def models_present(pairing: Pairing, out: pathlib.Path) -> bool:
    """Whether both runs of a pairing have their model files here (a copied run folder may not)."""
    return all(
        model_path(Run(algo, pairing.env_id, pairing.seed).folder(out), algo, pairing.env_id).exists()
        for algo in (pairing.team_algo, pairing.other_algo)
    )


def crossplay_grid(runs: list[Run], out: pathlib.Path) -> tuple[list[Pairing], dict[Run, str]]:
    """Every ordered pair (self-play too) of the algorithms with a finished run of each competitive task and seed,
    and the finished runs' model digests."""
    competitive = [run for run in runs if run.env_id in CROSSPLAY_TEAMS and run.algo != "random"]
    digests = model_digests(competitive, out)
    pairings = []
    for env_id, seed in dict.fromkeys((run.env_id, run.seed) for run in competitive):
        algos = [run.algo for run in digests if (run.env_id, run.seed) == (env_id, seed)]
        pairings += [Pairing(env_id, seed, team, other) for team in algos for other in algos]
    return pairings, digests


def pairing_done(pairing: Pairing, out: pathlib.Path, digests: dict[Run, str], settings: dict) -> bool:
    """Whether the pairing's JSON exists, complete, for the same held-out episodes and the runs' current models
    (a run trained again, after a kill, gets its pairings evaluated again)."""
    try:
        result = json.loads(pairing.path(out).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return False
    team_run, other_run = (Run(algo, pairing.env_id, pairing.seed) for algo in (pairing.team_algo, pairing.other_algo))
    return (
        result.get("models") == {"team": digests.get(team_run), "other": digests.get(other_run)}
        and result.get("episodes") == settings["episodes"]
        and result.get("episode_seed") == settings["episode_seed"]
    )


def do_crossplay(pairings: list[Pairing], options: argparse.Namespace) -> list[dict]:
    """Evaluate the pairings of one task and seed in a process of their own: their results."""
    env_id, seed = pairings[0].env_id, pairings[0].seed
    algos = list(dict.fromkeys(algo for pairing in pairings for algo in (pairing.team_algo, pairing.other_algo)))
    folder = pairings[0].folder(options.out)
    folder.mkdir(parents=True, exist_ok=True)
    runs = [f"{algo}={Run(algo, env_id, seed).folder(options.out)}" for algo in algos]
    command = [sys.executable, str(HERE / "benchmark_crossplay.py"), str(folder), "--env", env_id, "--seed", str(seed)]
    command += ["--team", CROSSPLAY_TEAMS[env_id], "--runs", *runs]
    command += ["--pairs", *(f"{pairing.team_algo}:{pairing.other_algo}" for pairing in pairings)]
    command += ["--episodes", str(options.episodes), "--episode-seed", str(options.episode_seed)]
    command += ["--threads", str(options.threads)]
    code, _, _ = measured(command, folder / "crossplay.log", options.threads)
    if code != 0:
        raise RuntimeError(f"cross-play exited with {code}: see {folder / 'crossplay.log'}")
    return [json.loads(pairing.path(options.out).read_text()) for pairing in pairings]


def crossplay_line(done: int, total: int, pairing: Pairing, result: dict) -> str:
    metrics = ", ".join(f"{metric}={value:.4g}" for metric, value in result["metrics"].items())
    return f"[crossplay {done}/{total}] {pairing}: {metrics}"


def run_crossplay(pairings: list[Pairing], options: argparse.Namespace) -> list[Pairing]:
    """Evaluate ``pairings``, one process per task and seed, ``options.jobs`` at a time, printing a line per
    pairing; the pairings that failed."""
    groups: dict[tuple[str, int], list[Pairing]] = {}
    for pairing in pairings:
        groups.setdefault((pairing.env_id, pairing.seed), []).append(pairing)
    failed, done = [], 0
    with concurrent.futures.ThreadPoolExecutor(max_workers=options.jobs) as pool:
        futures = {pool.submit(do_crossplay, group, options): group for group in groups.values()}
        for future in concurrent.futures.as_completed(futures):
            group = futures[future]
            try:
                results = future.result()
            except Exception as error:  # reported; the other tasks and seeds go on
                failed += group
                for pairing in group:
                    done += 1
                    print(f"[crossplay {done}/{len(pairings)}] {pairing}: FAILED: {error}", flush=True)
                continue
            for pairing, result in zip(group, results, strict=True):
                done += 1
                print(crossplay_line(done, len(pairings), pairing, result), flush=True)
    return failed


def write_crossplay_table(out: pathlib.Path, pairings: list[Pairing], settings: dict, digests: dict) -> pd.DataFrame:
    """``crossplay.csv``: one row per finished pairing and metric (atomically)."""
    rows = []
    for pairing in pairings:
        if not pairing_done(pairing, out, digests, settings):
            continue
        result = json.loads(pairing.path(out).read_text())
        common = {key: result[key] for key in ("env_id", "seed", "team", "team_algorithm", "other_algorithm")}
        rows += [
            {**common, "metric": metric, "value": value, "episodes": result["episodes"]}
            for metric, value in result["metrics"].items()
        ]
    table = pd.DataFrame(rows, columns=CROSSPLAY_COLUMNS)
    write_text_atomically(out / "crossplay.csv", table.to_csv(index=False))
    return table


def write_tables(out: pathlib.Path) -> pd.DataFrame:
    """``benchmark.csv`` and ``curves.csv`` from every finished run under ``out`` (atomically)."""
    rows, curves = [], []
    for path in sorted(out.glob("runs/*/*/seed*/result.json")):
        result = json.loads(path.read_text())
        run = {key: result[key] for key in ("algorithm", "env_id", "seed")}
        common = {key: result[key] for key in ("steps", "updates", "wall_s", "cpu_s", "matmul_gflops", "episodes")}
        rows += [{**run, "metric": metric, "value": value, **common} for metric, value in result["metrics"].items()]
        run_curves = pd.read_csv(path.with_name("curves.csv"))
        if not run_curves.empty:  # the random policy's are
            curves.append(run_curves.assign(**run)[CURVE_COLUMNS])
    table = pd.DataFrame(rows, columns=[*COLUMNS, "episodes"])
    write_text_atomically(out / "benchmark.csv", table.to_csv(index=False))
    curve_table = pd.concat(curves) if curves else pd.DataFrame(columns=CURVE_COLUMNS)
    write_text_atomically(out / "curves.csv", curve_table.to_csv(index=False))
    return table


def progress_line(done: int, total: int, run: Run, result: dict) -> str:
    metrics = ", ".join(f"{metric}={value:.4g}" for metric, value in result["metrics"].items())
    cost = f"{result['steps']} steps, {result['updates']} updates, {result['wall_s']} s wall, {result['cpu_s']} s CPU"
    return f"[{done}/{total}] {run}: {metrics} ({cost})"


def run_grid(runs: list[Run], options: argparse.Namespace, settings: dict, gflops: float) -> list[Run]:
    """Run ``runs``, ``options.jobs`` at a time, printing a line as each finishes; the runs that failed."""
    failed = []
    with concurrent.futures.ThreadPoolExecutor(max_workers=options.jobs) as pool:
        futures = {pool.submit(do_run, run, options, settings, gflops): run for run in runs}
        for done, future in enumerate(concurrent.futures.as_completed(futures), start=1):
            run = futures[future]
            try:
                print(progress_line(done, len(runs), run, future.result()), flush=True)
            except Exception as error:  # reported; the other runs go on
                failed.append(run)
                print(f"[{done}/{len(runs)}] {run}: FAILED: {error}", flush=True)
            write_tables(options.out)
    return failed


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", default=["maddpg", "iddpg", "matd3"])
    parser.add_argument("--envs", nargs="+", default=MPE_IDS, help="env ids (default: the six MPE tasks)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--jobs", type=int, default=1, help="runs at a time")
    parser.add_argument("--threads", type=int, default=1, help="torch threads of each run")
    parser.add_argument("-n", "--n-timesteps", type=int, help="budget of every run (default: each entry's)")
    parser.add_argument("--params", nargs="*", default=[], help="rl-zoo3 -params over every entry, key:value")
    parser.add_argument("--episodes", type=int, default=100, help="held-out evaluation episodes per final model")
    parser.add_argument("--episode-seed", type=int, default=10_000, help="reset seed of the first of them")
    parser.add_argument("--eval-freq", type=int, help="rl-zoo3's learning-curve evaluations (default: rl-zoo3's)")
    parser.add_argument("--eval-episodes", type=int, help="episodes of each of them (default: rl-zoo3's)")
    parser.add_argument("--curve-points", type=int, default=50, help="bins of the training episodes' curves")
    parser.add_argument("--matmul-blocks", type=int, default=15, help="blocks of 100 products of the speed test")
    parser.add_argument("--no-random", action="store_true", help="leave out the random-policy rows")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/benchmark"))
    options = parser.parse_args(argv)
    for name in ("jobs", "threads", "episodes", "curve_points", "matmul_blocks"):
        if getattr(options, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be at least 1, not {getattr(options, name)}")
    options.out = options.out.resolve()
    return options


def main(argv: list[str] | None = None) -> int:
    options = parse_args(argv)
    check_grid(options.algos, options.envs, options.seeds, options.episode_seed, options.episodes)
    settings = {name: getattr(options, name) for name in SETTINGS}
    grid = [Run(algo, env_id, seed) for env_id in options.envs for algo in options.algos for seed in options.seeds]
    grid += [] if options.no_random else [Run("random", env_id, 0) for env_id in options.envs]
    pending = [run for run in grid if not finished(run, options.out, settings)]
    print(f"{len(grid) - len(pending)} of {len(grid)} runs finished before; {len(pending)} to run", flush=True)
    options.out.mkdir(parents=True, exist_ok=True)
    failed = []
    if pending:
        threads = sorted({1, options.threads})
        machine = {f"matmul_gflops_{n}_threads": matmul_gflops(n, options.matmul_blocks) for n in threads}
        write_text_atomically(options.out / "machine.json", json.dumps(machine))
        gflops = machine[f"matmul_gflops_{options.threads}_threads"]["median"]
        failed = run_grid(pending, options, settings, gflops)
    write_tables(options.out)
    pairings, digests = crossplay_grid(grid, options.out)
    failed_pairings = []
    if pairings:
        pending_pairings = [p for p in pairings if not pairing_done(p, options.out, digests, settings)]
        modelless = [p for p in pending_pairings if not models_present(p, options.out)]
        pending_pairings = [p for p in pending_pairings if p not in modelless]
        print(
            f"{len(pairings) - len(pending_pairings) - len(modelless)} of {len(pairings)} cross-play pairings "
            f"finished before; {len(pending_pairings)} to evaluate",
            flush=True,
        )
        if modelless:
            print(
                f"{len(modelless)} pairings need models that are not under {options.out} (run folders copied "
                f"without them), e.g. {modelless[0]}: delete those runs' folders to train them again",
                flush=True,
            )
        failed_pairings = run_crossplay(pending_pairings, options)
        write_crossplay_table(options.out, pairings, settings, digests)
    if failed:
        print(f"{len(failed)} runs failed (run the same command again to redo them): {[str(r) for r in failed]}")
    if failed_pairings:
        print(f"{len(failed_pairings)} cross-play pairings failed (run the same command again to redo them)")
    return 1 if failed or failed_pairings else 0


if __name__ == "__main__":
    sys.exit(main())
