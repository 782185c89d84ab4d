"""The benchmark's tools (issue 32): the grid runner, its statistics and the results pages' tables.

The smoke grid (MADDPG and IDDPG on cooperative navigation, two seeds, 200 steps, 5 evaluation
episodes) runs ``benchmarks/benchmark.py`` as a user would, then again to check that finished runs
are skipped and half-written ones redone; a competitive smoke grid (keep-away, normalised
observations) checks the cross-play; the statistics and the pages run on small tables whose values
can be checked by hand.
"""

from __future__ import annotations

import json
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import benchmark  # noqa: E402
import benchmark_crossplay  # noqa: E402
import benchmark_evaluate  # noqa: E402
import benchmark_stats  # noqa: E402
import results_pages  # noqa: E402

ENV_ID = "sb3_maddpg/SimpleSpread-v0"
SMOKE = ["--algos", "maddpg", "iddpg", "--envs", ENV_ID, "--seeds", "0", "1", "-n", "200", "--episodes", "5"]
# One env: the MPE entries step 64 batched worlds, which would round the smoke budgets up to whole vector steps.
SMOKE += ["--params", "learning_starts:100", "n_envs:1", "--curve-points", "4", "--jobs", "1", "--matmul-blocks", "2"]


#: Keep-away with normalised observations (its entry has none), so that each run has statistics of its own.
COMPETITIVE_ID = "sb3_maddpg/SimplePush-v0"
CROSSPLAY_SMOKE = ["--algos", "maddpg", "iddpg", "--envs", COMPETITIVE_ID, "--seeds", "0", "1", "-n", "300"]
CROSSPLAY_SMOKE += ["--episodes", "4", "--params", "learning_starts:100", "n_envs:1", 'normalize:"dict(norm_obs=True)"']
CROSSPLAY_SMOKE += ["--curve-points", "4", "--jobs", "1", "--matmul-blocks", "2", "--no-random"]


def run_benchmark(out: pathlib.Path, options: list[str] = SMOKE) -> str:
    """``benchmark.py`` on a smoke grid in its own process: its output (it must succeed)."""
    command = [sys.executable, str(ROOT / "benchmarks" / "benchmark.py"), *options, "--out", str(out)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("benchmark")
    return out, run_benchmark(out)


def run_folder(out: pathlib.Path, algo: str, seed: int) -> pathlib.Path:
    return out / "runs" / algo / "sb3_maddpg-SimpleSpread-v0" / f"seed{seed}"


def test_the_smoke_grid_writes_one_row_per_run_and_metric(smoke):
    out, output = smoke
    table = pd.read_csv(out / "benchmark.csv")
    assert list(table.columns) == [*benchmark.COLUMNS, "episodes"]
    runs = table.groupby(["algorithm", "seed"]).metric.apply(frozenset)
    assert sorted(runs.index) == [("iddpg", 0), ("iddpg", 1), ("maddpg", 0), ("maddpg", 1), ("random", 0)]
    assert len(set(runs)) == 1 and {"return", "landmark_distance_mean", "collisions"} <= next(iter(runs))
    assert len(table) == 5 * len(next(iter(runs)))
    trained = table[table.algorithm != "random"]
    assert (trained.steps == 200).all() and (trained.updates > 0).all(), "the budget override and -params apply"
    assert (trained.wall_s > 0).all() and (trained.cpu_s > 0).all() and (table.matmul_gflops > 0).all()
    assert (table[table.algorithm == "random"].steps == 0).all() and (table.episodes == 5).all()
    assert table.groupby("algorithm").value.apply(lambda v: v.notna().all()).all()
    progress = [line for line in output.splitlines() if line.startswith("[")]
    assert len(progress) == 5 and all("/5] " in line and "return=" in line for line in progress), output
    curves = pd.read_csv(out / "curves.csv")
    assert list(curves.columns) == benchmark.CURVE_COLUMNS
    assert set(curves.groupby(["algorithm", "seed"]).groups) == {
        ("iddpg", 0),
        ("iddpg", 1),
        ("maddpg", 0),
        ("maddpg", 1),
    }
    assert set(curves.source) == {"monitor"} and "return" in set(curves.metric) and curves.steps.max() <= 200


def test_a_second_invocation_skips_finished_runs(smoke, capsys):
    out, _ = smoke
    results = sorted(out.glob("runs/*/*/seed*/result.json"))
    stamps = {path: path.stat().st_mtime_ns for path in results}
    assert len(results) == 5 and benchmark.main([*SMOKE, "--out", str(out)]) == 0
    assert "5 of 5 runs finished before; 0 to run" in capsys.readouterr().out
    assert {path: path.stat().st_mtime_ns for path in results} == stamps


def test_only_a_complete_result_counts_as_finished(tmp_path, capsys):
    run, settings = benchmark.Run("maddpg", ENV_ID, 3), {"n_timesteps": 200}
    assert not benchmark.finished(run, tmp_path, settings)
    run.folder(tmp_path).mkdir(parents=True)
    (run.folder(tmp_path) / ".result.json.123.tmp").write_text("{}")  # a write the kill cut short
    assert not benchmark.finished(run, tmp_path, settings)
    (run.folder(tmp_path) / "result.json").write_text('{"settings": {"n_timesteps"')
    assert not benchmark.finished(run, tmp_path, settings)
    assert "is not a complete result" in capsys.readouterr().out
    (run.folder(tmp_path) / "result.json").write_text(json.dumps({"settings": settings}))
    assert benchmark.finished(run, tmp_path, settings)


@pytest.mark.slow  # trains one run again and evaluates two: about 20 s
def test_a_half_written_run_is_redone(smoke):
    out, _ = smoke
    before = pd.read_csv(out / "benchmark.csv")
    # Killed in training: no train.json, whatever else is there. Killed in evaluation: train.json and a
    # result.json cut short (as a non-atomic copy would leave it).
    killed_in_training, killed_in_evaluation = run_folder(out, "iddpg", 1), run_folder(out, "maddpg", 1)
    (killed_in_training / "result.json").unlink()
    (killed_in_training / "train.json").unlink()
    (killed_in_evaluation / "result.json").write_text('{"algorithm": "maddpg", ')
    trained_at = (killed_in_evaluation / "train.json").stat().st_mtime_ns
    log_at = (killed_in_training / "train.log").stat().st_mtime_ns
    output = run_benchmark(out)
    assert "3 of 5 runs finished before; 2 to run" in output and "not a complete result" in output
    assert (killed_in_training / "train.log").stat().st_mtime_ns != log_at, "trained again"
    assert (killed_in_evaluation / "train.json").stat().st_mtime_ns == trained_at, "evaluated only"
    assert json.loads((killed_in_evaluation / "result.json").read_text())["seed"] == 1
    # Same seed, same result: the redone runs give the rows they gave before (the times and the machine's
    # speed are those of the new attempt).
    measured = ["wall_s", "cpu_s", "matmul_gflops"]
    after = pd.read_csv(out / "benchmark.csv")
    pd.testing.assert_frame_equal(after.drop(columns=measured), before.drop(columns=measured))


def test_a_finished_run_with_other_settings_stops_the_benchmark(smoke):
    out, _ = smoke
    other = [*SMOKE[: SMOKE.index("-n") + 1], "300", *SMOKE[SMOKE.index("-n") + 2 :], "--out", str(out)]
    with pytest.raises(SystemExit, match=r"was made with the settings .*'n_timesteps': 200.*delete .*seed0"):
        benchmark.main(other)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--algos", "ddpg"], r"Unknown --algos \['ddpg'\]: choose from \['iddpg', 'maddpg', 'matd3'\]"),
        (["--envs", "SimpleSpread-v0"], r"Unregistered --envs \['SimpleSpread-v0'\]"),
        (["--seeds", "0", "--episode-seed", "1"], r"reach the held-out episodes .* raise --episode-seed"),
    ],
)
def test_a_bad_grid_is_refused_before_any_run(tmp_path, options, message):
    with pytest.raises(SystemExit, match=message):
        benchmark.main(["--envs", ENV_ID, *options, "--out", str(tmp_path)])
    assert not (tmp_path / "runs").exists()


def synthetic_table() -> pd.DataFrame:
    """Four seeds of MADDPG (1, 2, 3, 100), IDDPG (0, 0, 0, 5) and MATD3 (MADDPG's values) on a higher-is-better
    metric, a lower-is-better one and one without a direction, and one random run."""
    values = {"maddpg": [1, 2, 3, 100], "iddpg": [0, 0, 0, 5], "matd3": [1, 2, 3, 100], "random": [7]}
    rows = [
        {"algorithm": algo, "env_id": ENV_ID, "seed": seed, "metric": metric, "value": float(value)}
        for algo, seeds in values.items()
        for seed, value in enumerate(seeds)
        for metric in ("return", "landmark_distance_mean", "return/agent")
    ]
    return pd.DataFrame(rows)


def statistic(summary: pd.DataFrame, algorithm: str, metric: str, name: str) -> pd.Series:
    row = summary[(summary.algorithm == algorithm) & (summary.metric == metric) & (summary.statistic == name)]
    assert len(row) == 1, (algorithm, metric, name)
    return row.iloc[0]


def test_the_statistics_of_a_small_table_by_hand():
    summary = benchmark_stats.summarise(synthetic_table(), reps=300, seed=0)
    # IQM of 1, 2, 3, 100: the middle two runs, (2 + 3) / 2; the mean is pulled up by the outlier.
    iqm, mean = statistic(summary, "maddpg", "return", "iqm"), statistic(summary, "maddpg", "return", "mean")
    assert iqm.value == pytest.approx(2.5) and mean.value == pytest.approx(26.5) and iqm.runs == 4
    assert iqm.low <= iqm.value <= iqm.high and iqm.low >= 1 and iqm.high <= 100
    # P(MADDPG > IDDPG): of the 16 pairs, 1, 2 and 3 beat the three zeros and 100 beats all four: 13 / 16.
    higher = statistic(summary, "maddpg", "return", "probability_of_improvement_over_iddpg")
    assert higher.value == pytest.approx(13 / 16) and higher.low <= higher.value <= higher.high
    # A distance is better lower: only 1, 2 and 3 against the 5 are improvements, 3 / 16.
    lower = statistic(summary, "maddpg", "landmark_distance_mean", "probability_of_improvement_over_iddpg")
    assert lower.value == pytest.approx(3 / 16) and lower.better == "lower"
    assert statistic(summary, "maddpg", "return", "probability_of_improvement_over_matd3").value == 0.5
    random = statistic(summary, "random", "return", "iqm")
    assert random.value == 7 and np.isnan(random.low) and random.runs == 1
    no_direction = summary[summary.metric == "return/agent"]
    assert set(no_direction.better) == {"none"} and not no_direction.statistic.str.startswith("prob").any()
    pd.testing.assert_frame_equal(summary, benchmark_stats.summarise(synthetic_table(), reps=300, seed=0))


def test_the_statistics_script_writes_the_summary_and_figures(tmp_path):
    synthetic_table().to_csv(tmp_path / "benchmark.csv", index=False)
    curves = [
        {"algorithm": algo, "env_id": ENV_ID, "seed": seed, "source": "monitor", "steps": step, "metric": "return"}
        | {"value": float(seed + step / 100 + (algo == "maddpg"))}
        for algo in ("maddpg", "iddpg")
        for seed in range(3)
        for step in (100, 200, 300)
    ]
    pd.DataFrame(curves).to_csv(tmp_path / "curves.csv", index=False)
    benchmark_stats.main([str(tmp_path / "benchmark.csv"), "--reps", "100"])
    summary = pd.read_csv(tmp_path / "stats" / "summary.csv")
    assert list(summary.columns) == benchmark_stats.SUMMARY_COLUMNS
    for kind in ("profiles", "curves"):
        assert (tmp_path / "stats" / f"sb3_maddpg-SimpleSpread-v0_{kind}.png").stat().st_size > 10_000
    (tmp_path / "bad.csv").write_text("algorithm,value\nmaddpg,1\n")
    with pytest.raises(SystemExit, match=r"lacks the columns \['env_id', 'seed', 'metric'\]"):
        benchmark_stats.main([str(tmp_path / "bad.csv")])


@pytest.fixture(scope="module")
def crossplay_smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("crossplay")
    return out, run_benchmark(out, CROSSPLAY_SMOKE)


PAIRS = [("iddpg", "iddpg"), ("iddpg", "maddpg"), ("maddpg", "iddpg"), ("maddpg", "maddpg")]


def test_the_crossplay_rows_cover_every_ordered_pair_and_seed(crossplay_smoke):
    out, output = crossplay_smoke
    table = pd.read_csv(out / "crossplay.csv")
    assert list(table.columns) == benchmark.CROSSPLAY_COLUMNS
    assert set(table.team) == {"adversary"} and (table.episodes == 4).all() and table.value.notna().all()
    pairings = table.groupby(["seed", "team_algorithm", "other_algorithm"]).metric.apply(frozenset)
    assert sorted(pairings.index) == [(seed, *pair) for seed in (0, 1) for pair in PAIRS]
    assert len(set(pairings)) == 1 and {"team_return", "other_return", "return/adversary"} <= next(iter(pairings))
    progress = [line for line in output.splitlines() if line.startswith("[crossplay ")]
    assert len(progress) == 8 and all("/8] sb3_maddpg/SimplePush-v0 seed " in line for line in progress), output
    # Self-play is the run's own evaluation: the same episodes, env and statistics give the same figures.
    selfplay = table[table.team_algorithm == table.other_algorithm]
    own = pd.read_csv(out / "benchmark.csv").rename(columns={"algorithm": "team_algorithm"})
    joined = selfplay.merge(own, on=["env_id", "seed", "team_algorithm", "metric"], suffixes=("", "_own"))
    assert len(joined) == len(selfplay[~selfplay.metric.isin(["team_return", "other_return"])]) > 0
    np.testing.assert_allclose(joined.value, joined.value_own)
    # A one-agent team's return is its agent's.
    wide = table.pivot_table(index=["seed", "team_algorithm", "other_algorithm"], columns="metric", values="value")
    np.testing.assert_allclose(wide["team_return"], wide["return/adversary"], rtol=1e-5)  # float32 rewards
    np.testing.assert_allclose(wide["other_return"], wide["return/agent"], rtol=1e-5)


def test_a_second_invocation_skips_the_finished_pairings(crossplay_smoke, capsys):
    out, _ = crossplay_smoke
    files = sorted(out.glob("crossplay/*/seed*/*-vs-*.json"))
    stamps = {path: path.stat().st_mtime_ns for path in files}
    assert len(files) == 8 and benchmark.main([*CROSSPLAY_SMOKE, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "8 of 8 cross-play pairings finished before; 0 to evaluate" in printed and "[crossplay" not in printed
    assert {path: path.stat().st_mtime_ns for path in files} == stamps


def test_run_folders_kept_without_their_models_need_no_models(crossplay_smoke, tmp_path, capsys):
    """The docs keep the runs' results and pairings, not the models: the same command on such a copy finds every
    run and pairing finished (each result.json names its model), and says which pairings it cannot evaluate."""
    out, _ = crossplay_smoke
    copy = tmp_path / "docs-copy"
    shutil.copytree(out, copy, ignore=shutil.ignore_patterns("logs"))
    results = sorted(copy.glob("runs/*/*/seed*/result.json"))
    trained = [path for path in results if "/random/" not in str(path)]
    assert trained and all(json.loads(path.read_text())["model_sha256"] for path in trained)
    assert benchmark.main([*CROSSPLAY_SMOKE, "--out", str(copy)]) == 0
    assert "8 of 8 cross-play pairings finished before; 0 to evaluate" in capsys.readouterr().out
    (copy / "crossplay" / "sb3_maddpg-SimplePush-v0" / "seed1" / "maddpg-vs-iddpg.json").unlink()
    assert benchmark.main([*CROSSPLAY_SMOKE, "--out", str(copy)]) == 0
    printed = capsys.readouterr().out
    assert "7 of 8 cross-play pairings finished before; 0 to evaluate" in printed
    assert "1 pairings need models that are not under" in printed and "delete those runs' folders" in printed


@pytest.mark.slow  # evaluates two pairings again in a process: about 15 s
def test_a_half_written_or_stale_pairing_is_evaluated_again(crossplay_smoke):
    out, _ = crossplay_smoke
    before = pd.read_csv(out / "crossplay.csv")
    folder = out / "crossplay" / "sb3_maddpg-SimplePush-v0"
    cut_short, stale = folder / "seed1" / "maddpg-vs-iddpg.json", folder / "seed1" / "iddpg-vs-iddpg.json"
    cut_short.write_text('{"env_id": ')  # as a non-atomic copy would leave it
    result = json.loads(stale.read_text())
    stale.write_text(json.dumps({**result, "models": {"team": "0" * 64, "other": "0" * 64}}))  # a run trained again
    kept = folder / "seed0" / "maddpg-vs-iddpg.json"
    kept_at = kept.stat().st_mtime_ns
    output = run_benchmark(out, CROSSPLAY_SMOKE)
    assert "6 of 8 cross-play pairings finished before; 2 to evaluate" in output
    assert kept.stat().st_mtime_ns == kept_at
    pd.testing.assert_frame_equal(pd.read_csv(out / "crossplay.csv"), before)


def test_each_model_acts_on_observations_normalised_with_its_own_runs_statistics(crossplay_smoke):
    out, _ = crossplay_smoke
    models, statistics = {}, {}
    env = benchmark_evaluate.SuccessRecorder(benchmark_evaluate.gym.make(COMPETITIVE_ID))
    for algo in ("maddpg", "iddpg"):
        run_dir = benchmark.Run(algo, COMPETITIVE_ID, 0).folder(out)
        models[algo] = benchmark_evaluate.ZOO_ALGOS[algo].load(
            benchmark_evaluate.model_path(run_dir, algo, COMPETITIVE_ID), device="cpu"
        )
        statistics[algo] = benchmark_evaluate.run_statistics(run_dir, algo, COMPETITIVE_ID, env)
        assert statistics[algo] is not None and statistics[algo].norm_obs
    assert not np.allclose(statistics["maddpg"].obs_rms.mean, statistics["iddpg"].obs_rms.mean)
    in_team = np.array([team == "adversary" for team in env.unwrapped.agent_spec.teams])
    mix = benchmark_crossplay.TeamMix
    policy = mix(models["maddpg"], statistics["maddpg"], models["iddpg"], statistics["iddpg"], in_team)
    observation, _ = env.reset(seed=10_000)
    action, _ = policy.predict(observation, deterministic=True)

    def act(algo: str, under: str) -> np.ndarray:
        return models[algo].predict(statistics[under].normalize_obs(observation), deterministic=True)[0]

    np.testing.assert_array_equal(action[in_team], act("maddpg", "maddpg")[in_team])
    np.testing.assert_array_equal(action[~in_team], act("iddpg", "iddpg")[~in_team])
    # One run's statistics for both models would have given other actions.
    assert not np.allclose(action[in_team], act("maddpg", "iddpg")[in_team])
    assert not np.allclose(action[~in_team], act("iddpg", "maddpg")[~in_team])


def synthetic_crossplay() -> pd.DataFrame:
    """Two seeds of a task whose adversary and agent returns in each pairing can be rescaled by hand."""
    # (seed, adversary algorithm, agent algorithm): (adversary's return, agent's return)
    returns = {
        (0, "maddpg", "maddpg"): (0.0, 0.0),
        (0, "maddpg", "iddpg"): (4.0, -4.0),
        (0, "iddpg", "maddpg"): (-2.0, 2.0),
        (0, "iddpg", "iddpg"): (2.0, -2.0),
        (1, "maddpg", "maddpg"): (1.0, 1.0),
        (1, "maddpg", "iddpg"): (3.0, 1.0),
        (1, "iddpg", "maddpg"): (1.0, 3.0),
        (1, "iddpg", "iddpg"): (1.0, 1.0),
    }
    rows = [
        {"env_id": COMPETITIVE_ID, "seed": seed, "team": "adversary", "team_algorithm": team, "other_algorithm": other}
        | {"metric": metric, "value": value, "episodes": 100}
        for (seed, team, other), pair in returns.items()
        for metric, value in zip(("team_return", "other_return"), pair, strict=True)
    ]
    return pd.DataFrame(rows)


def test_the_crossplay_statistics_of_a_small_table_by_hand(tmp_path):
    scores = benchmark_stats.normalised_scores(synthetic_crossplay()).set_index(["seed", "role", "algorithm"]).value
    # Seed 0, adversaries: returns 0 and 4 (MADDPG's), -2 and 2 (IDDPG's) between -2 and 4:
    # (1/3 + 1) / 2 and (0 + 2/3) / 2.
    assert scores[0, "adversary", "maddpg"] == pytest.approx(2 / 3)
    assert scores[0, "adversary", "iddpg"] == pytest.approx(1 / 3)
    # Seed 0, agents: MADDPG's 0 and 2, IDDPG's -4 and -2, between -4 and 2.
    assert scores[0, "other", "maddpg"] == pytest.approx((4 / 6 + 1) / 2)
    assert scores[0, "other", "iddpg"] == pytest.approx((0 + 2 / 6) / 2)
    # Seed 1: MADDPG 1 and 3 between 1 and 3 in both roles, IDDPG 1 and 1.
    assert scores[1, "adversary", "maddpg"] == pytest.approx(0.5) and scores[1, "other", "iddpg"] == 0
    summary = benchmark_stats.summarise_crossplay(synthetic_crossplay(), reps=200, seed=0)
    assert list(summary.columns) == benchmark_stats.CROSSPLAY_SUMMARY_COLUMNS

    def row(role: str, measure: str, algorithm: str, statistic: str) -> pd.Series:
        found = summary[
            (summary.role == role)
            & (summary.measure == measure)
            & (summary.algorithm == algorithm)
            & (summary.statistic == statistic)
        ]
        assert len(found) == 1, (role, measure, algorithm, statistic)
        return found.iloc[0]

    mean = row("adversary", "normalised_score", "maddpg", "mean")
    assert mean.value == pytest.approx((2 / 3 + 0.5) / 2) and mean.runs == 2 and mean.low <= mean.value <= mean.high
    # MADDPG's adversaries beat IDDPG's on both seeds (2/3 > 1/3, 0.5 > 0): every pair of runs is an improvement.
    assert row("adversary", "normalised_score", "maddpg", "probability_of_improvement_over_iddpg").value == 1.0
    # The direct comparison: against MADDPG's agents 0 - (-2), against IDDPG's 4 - 2 (seed 0); 0 and 2 (seed 1).
    advantage = row("adversary", "return_advantage_over_iddpg", "maddpg", "mean")
    assert advantage.value == pytest.approx((2 + 1) / 2)
    # The agents: against MADDPG's adversaries 0 - (-4), against IDDPG's 2 - (-2) (seed 0); 0 and 2 (seed 1).
    assert row("other", "return_advantage_over_iddpg", "maddpg", "mean").value == pytest.approx((4 + 1) / 2)
    assert not summary.measure.str.endswith("matd3").any(), "no MATD3 in the table: no comparison with it"
    synthetic_table().to_csv(tmp_path / "benchmark.csv", index=False)
    synthetic_crossplay().to_csv(tmp_path / "crossplay.csv", index=False)
    benchmark_stats.main([str(tmp_path / "benchmark.csv"), "--reps", "100", "--no-figures"])
    pd.testing.assert_frame_equal(
        pd.read_csv(tmp_path / "stats" / "crossplay_summary.csv"),
        benchmark_stats.summarise_crossplay(synthetic_crossplay(), reps=100, seed=0),
        check_dtype=False,
    )
    assert (tmp_path / "stats" / "crossplay_scores.csv").exists()


PAGE = """Cooperative navigation
======================

Prose that the script leaves alone.

.. begin benchmark table spread (written by benchmarks/results_pages.py from the benchmark's summary.csv)
.. end benchmark table spread

More prose.
"""
#: A competitive task without self-play rows in the synthetic summary but with cross-play ones.
KEEP_AWAY = """Keep-away
=========

.. begin benchmark table keep_away
.. end benchmark table keep_away

.. begin benchmark crossplay keep_away
.. end benchmark crossplay keep_away
"""
README = """# sb3-maddpg

<!-- begin benchmark table readme -->
<!-- end benchmark table readme -->

## Layout
"""


def partial_benchmark(tmp_path: pathlib.Path) -> tuple[pathlib.Path, list[str]]:
    """A root whose pages have markers, and a partial benchmark's files: the synthetic table (cooperative
    navigation only) with its runs' columns, its summary, the synthetic cross-play's summary (keep-away) and a
    sample-efficiency figure; the root and ``results_pages.py``'s arguments."""
    data = tmp_path / "data"
    data.mkdir()
    table = synthetic_table()
    trained = table.algorithm != "random"
    table = table.assign(
        steps=trained * 1000,
        updates=trained * 250,
        wall_s=trained * (10.0 + table.seed),
        cpu_s=trained * (20.0 + table.seed),
        matmul_gflops=40.0 + table.seed,
        episodes=100,
    )
    table.to_csv(data / "benchmark.csv", index=False)
    benchmark_stats.summarise(table, reps=200, seed=0).to_csv(data / "summary.csv", index=False)
    crossplay = benchmark_stats.summarise_crossplay(synthetic_crossplay(), reps=200, seed=0)
    crossplay.to_csv(data / "crossplay_summary.csv", index=False)
    (data / "sb3_maddpg-SimpleSpread-v0_curves.png").write_bytes(b"\x89PNG")
    root = tmp_path / "root"
    pages = {
        "docs/results/spread.rst": PAGE,
        "docs/results/keep_away.rst": KEEP_AWAY,
        "docs/results/speaker_listener.rst": PAGE.replace("table spread", "table speaker_listener"),
        "README.md": README,
    }
    for page, text in pages.items():
        (root / page).parent.mkdir(parents=True, exist_ok=True)
        (root / page).write_text(text)
    return root, [str(data / "summary.csv"), "--root", str(root)]


def rest_warnings(text: str) -> list[str]:
    docutils_core = pytest.importorskip("docutils.core")
    parsed = docutils_core.publish_doctree(text, settings_overrides={"report_level": 2, "halt_level": 5})
    return [node.astext() for node in parsed.findall() if node.tagname == "system_message" and node["level"] >= 2]


def test_the_pages_tables_are_what_the_script_writes(tmp_path, capsys):
    root, arguments = partial_benchmark(tmp_path)
    assert results_pages.main([*arguments, "--check"]) == 1
    assert "docs/results/spread.rst: its benchmark blocks differ" in capsys.readouterr().err
    assert results_pages.main(arguments) == 0 and results_pages.main([*arguments, "--check"]) == 0
    text = (root / "docs/results/spread.rst").read_text()
    assert text.startswith(PAGE.split(".. begin")[0]) and text.endswith(
        ".. end benchmark table spread\n\nMore prose.\n"
    )
    rows = [line for line in text.splitlines() if line.startswith("   * - ")]
    assert [row.removeprefix("   * - ") for row in rows] == [
        "policy",
        "MADDPG",
        "IDDPG",
        "MATD3",
        "random",
        results_pages.PAPER,
    ]
    assert "     - 2.500 [" in text and "     - 1.767 / 1.858" in text and "over 4 seeds" in text
    # Where the data came from: 13 runs, matmul 40 to 43 GFLOP/s, the trained runs' medians of 10-13 and 20-23 s.
    assert (
        "Where the data came from: 13 runs in ``benchmark.csv`` (MADDPG 4, IDDPG 4, MATD3 4, random 1), each "
        "evaluated on 100 held-out episodes, on machines whose float32 matmul (one thread) ran at 40.0 to 43.0 "
        "GFLOP/s; a trained run: 1,000 env steps, 250 updates, 12 s of wall time and 22 s of CPU time (medians)."
    ) in text
    # The curves are beside the summary, the profiles not: one figure, linked from the page's folder.
    assert ".. figure:: ../../../data/sb3_maddpg-SimpleSpread-v0_curves.png" in text and "_profiles" not in text
    assert not rest_warnings(text), "the table is not valid reST"
    # A task without rows keeps its markers and says so, with the command that runs it.
    waiting = (root / "docs/results/speaker_listener.rst").read_text()
    assert ".. begin benchmark table speaker_listener" in waiting and "list-table" not in waiting
    assert "The benchmark has not run on this task yet" in waiting
    assert "``python benchmarks/benchmark.py --envs sb3_maddpg/SimpleSpeakerListener-v0 --jobs 2" in waiting
    # Keep-away: no self-play rows, but the cross-play's Figure 5 scores per role.
    keep_away = (root / "docs/results/keep_away.rst").read_text()
    assert "The benchmark has not run on this task yet" in keep_away and "over 2 seeds" in keep_away
    crossplay = keep_away.split(".. begin benchmark crossplay keep_away")[1]
    roles = [line.removeprefix("   * - ") for line in crossplay.splitlines() if line.startswith("   * - ")]
    assert roles == ["role", "the adversary (``adversary``)", "the good agent (``other``)"]
    # The adversaries' scores (2/3 and 0.5 by hand): their IQM over two seeds is their mean; every MADDPG run
    # beats every IDDPG run; no MATD3 in the cross-play.
    adversary = crossplay.split("the adversary (``adversary``)")[1].split("   * - ")[0].split("     - ")[1:]
    assert adversary[0].startswith(f"{(2 / 3 + 0.5) / 2:.3f} [") and adversary[2].strip() == "--"
    assert adversary[3].startswith("1.00 [") and not rest_warnings(keep_away)
    # README.md: a row per task, with data or without.
    readme = (root / "README.md").read_text()
    assert readme.endswith("<!-- end benchmark table readme -->\n\n## Layout\n")
    lines = [line for line in readme.splitlines() if line.startswith("| ")]
    assert len(lines) == 1 + len(results_pages.TABLES)
    navigation = next(line for line in lines if "SimpleSpread" in line)
    assert "| landmark_distance_mean (lower is better) | 2.500 [" in navigation and "| 1.767 / 1.858 |" in navigation
    communication = next(line for line in lines if "SimpleSpeakerListener" in line)
    assert "| not run yet | not run yet | 84.0 % / 32.0 % |" in communication
    # A figure edited by hand, in a page, in README.md or in the cross-play, fails the check and names the file.
    for page, old, new in (
        ("docs/results/spread.rst", "2.500 [", "2.6 ["),
        ("README.md", "2.500 [", "2.6 ["),
        ("docs/results/keep_away.rst", "1.00 [", "0.99 ["),
    ):
        path = root / page
        original = path.read_text()
        path.write_text(original.replace(old, new, 1))
        assert results_pages.main([*arguments, "--check"]) == 1
        assert f"{page}: its benchmark blocks differ" in capsys.readouterr().err
        path.write_text(original)
    assert results_pages.main([*arguments, "--check"]) == 0


def test_without_a_summary_every_task_waits_for_the_benchmark(tmp_path, capsys):
    root, _ = partial_benchmark(tmp_path)
    arguments = ["--root", str(root)]
    assert results_pages.main(arguments) == 0 and "no summary at" in capsys.readouterr().out
    assert "The benchmark has not run on this task yet" in (root / "docs/results/spread.rst").read_text()
    assert "The benchmark has not run the cross-play" in (root / "docs/results/keep_away.rst").read_text()
    assert "| not run yet | not run yet | 1.767 / 1.858 |" in (root / "README.md").read_text()
    assert results_pages.main([*arguments, "--check"]) == 0
    with pytest.raises(SystemExit, match="No summary at"):  # a summary named on the command line must exist
        results_pages.main([str(tmp_path / "missing.csv"), *arguments])


def test_the_docs_tables_are_what_the_script_writes_from_the_docs_summary():
    """Every task page has its markers (the competitive ones a cross-play's too) and README.md its table's; the
    blocks are the script's, from the benchmark's summary in the docs once it is there, and before that the
    lines saying the benchmark has not run (none drifts)."""
    for table in results_pages.TABLES:
        text = _text(ROOT / table.page)
        assert results_pages.markers(table.name).search(text), f"{table.page} lacks the markers of {table.name}"
        if table.crossplay:
            assert results_pages.markers(table.name, "crossplay").search(text), f"{table.page}: cross-play"
    assert results_pages.README_MARKERS.search(_text(ROOT / "README.md")), "README.md lacks its table's markers"
    assert results_pages.main(["--check"]) == 0, "run python benchmarks/results_pages.py"


def _text(path: pathlib.Path) -> str:
    return path.read_text() if path.exists() else ""
