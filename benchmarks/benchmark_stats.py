"""The benchmark's statistics, with rliable: intervals, probabilities of improvement, profiles and curves.

    python benchmarks/benchmark_stats.py results/benchmark/benchmark.csv [--curves results/benchmark/curves.csv]

The statistics of Agarwal, Schwarzer, Castro, Courville and Bellemare (2021), "Deep Reinforcement
Learning at the Edge of the Statistical Precipice", computed with their library ``rliable``
(the ``benchmark`` extra), for each task (env id) and metric of ``benchmark.py``'s tidy table,
over each algorithm's runs (one per training seed):

- the mean and the interquartile mean (IQM: the mean of the middle 50 % of the runs), each with a
  95 % stratified-bootstrap interval (percentile method, ``--reps`` resamples of the runs);
- MADDPG's probability of improvement over IDDPG and over MATD3 (the probability that a run of
  MADDPG does better than a run of the other, ties counting half), with its interval;
- performance profiles (the fraction of runs that do better than each threshold), with intervals;
- sample-efficiency curves from ``curves.csv``: the IQM over seeds at each step, with intervals.

"Better" follows each metric's direction (``_common.DIRECTIONS``: a distance is better lower, a rate
higher; the summary's ``better`` column says which). A metric without one (``none``: a team's return,
or one team's success against the other in a competitive task, where one algorithm trains both
teams) gets its mean and IQM, but no probability of improvement or profile. The random policy is one
run: its mean and IQM are that run's value, without an interval.

From ``crossplay.csv`` (beside the table, or ``--crossplay``), per competitive task and role (``role``:
the cross-play team, e.g. ``adversary``, or ``other``: the other agents), over the training seeds:

- the MADDPG paper's Figure 5 score of each algorithm (per seed, the role's return in each pairing
  rescaled to [0, 1] between the role's worst and best pairing, averaged over the opponents faced):
  mean and IQM with intervals, and MADDPG's probability of improvement over IDDPG and MATD3 on it;
- a direct comparison: MADDPG's return in the role minus the baseline's in the same role against
  the same opponent (the other team fixed), averaged over opponents (``return_advantage_over_<algo>``;
  positive: MADDPG's team does better), mean and IQM with intervals.

Files under ``--out`` (default: ``stats`` beside the CSV): ``summary.csv`` (one row per task, metric,
algorithm and statistic: ``env_id, metric, better, algorithm, statistic, value, low, high, runs``),
``crossplay_scores.csv`` (the Figure 5 scores per seed: ``env_id, team, seed, role, algorithm, value``),
``crossplay_summary.csv`` (``env_id, team, role, measure, algorithm, statistic, value, low, high,
runs``; ``measure``: ``normalised_score`` or ``return_advantage_over_<algo>``),
``<env>_profiles.png`` and ``<env>_curves.png`` (``_common.figure_name``: ``sb3_maddpg-SimpleSpread-v0_curves.png``;
the results pages show them). Bootstrap resamples draw from NumPy's global
generator, seeded with ``--seed`` before each interval, so the same table gives the same file.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import textwrap

import matplotlib
import numpy as np
import pandas as pd
from _common import better, figure_name, write_text_atomically
from rliable import library as rly
from rliable import metrics, plot_utils

matplotlib.use("Agg")
import matplotlib.pyplot as plt

#: The algorithms MADDPG's probability of improvement is computed over, where the table has them.
BASELINES = ("iddpg", "matd3")
SUMMARY_COLUMNS = ["env_id", "metric", "better", "algorithm", "statistic", "value", "low", "high", "runs"]
REQUIRED_COLUMNS = ("algorithm", "env_id", "seed", "metric", "value")
CROSSPLAY_REQUIRED = ("env_id", "seed", "team", "team_algorithm", "other_algorithm", "metric", "value")
CROSSPLAY_SUMMARY_COLUMNS = ["env_id", "team", "role", "measure", "algorithm", "statistic", "value", "low", "high"]
CROSSPLAY_SUMMARY_COLUMNS += ["runs"]


def read_table(path: pathlib.Path, required: tuple[str, ...] = REQUIRED_COLUMNS) -> pd.DataFrame:
    """A tidy CSV of ``benchmark.py``, checked for the columns the statistics need."""
    table = pd.read_csv(path)
    missing = [column for column in required if column not in table.columns]
    if missing:
        raise SystemExit(f"{path} lacks the columns {missing}: give the benchmark.csv that benchmark.py writes.")
    return table


def signed(values: np.ndarray, direction: str) -> np.ndarray:
    """Scores where larger is better (a ``"lower"`` metric negated)."""
    return -values if direction == "lower" else values


def interval_estimates(score_dict: dict, func, reps: int, seed: int) -> tuple[dict, dict]:
    """rliable's point estimates and 95 % stratified-bootstrap intervals, reproducible from ``seed``."""
    np.random.seed(seed)  # noqa: NPY002  (rliable's resampling draws from NumPy's global generator)
    return rly.get_interval_estimates(score_dict, func, reps=reps)


def mean_and_iqm(scores: np.ndarray) -> np.ndarray:
    return np.array([metrics.aggregate_mean(scores), metrics.aggregate_iqm(scores)])


def run_scores(task: pd.DataFrame) -> dict[str, np.ndarray]:
    """Each algorithm's ``(runs, 1)`` scores of one task and metric, in seed order."""
    return {
        algo: group.sort_values("seed")["value"].to_numpy(float)[:, None]
        for algo, group in task.groupby("algorithm", sort=True)
    }


def task_rows(env_id: str, metric: str, scores: dict[str, np.ndarray], reps: int, seed: int) -> list[dict]:
    """The summary rows of one task and metric: mean and IQM of each algorithm, MADDPG's probabilities."""
    direction = better(metric)
    base = {"env_id": env_id, "metric": metric, "better": direction}
    rows = []
    for algo, values in scores.items():
        if len(values) < 2:  # the random policy's one run: no interval
            value = float(values.mean())
            rows += [
                {**base, "algorithm": algo, "statistic": s, "value": value, "runs": len(values)}
                for s in ("mean", "iqm")
            ]
            continue
        points, intervals = interval_estimates({algo: values}, mean_and_iqm, reps, seed)
        for k, statistic in enumerate(("mean", "iqm")):
            low, high = intervals[algo][:, k]
            rows.append(
                {
                    **base,
                    "algorithm": algo,
                    "statistic": statistic,
                    "value": points[algo][k],
                    "low": low,
                    "high": high,
                    "runs": len(values),
                }
            )
    for other in BASELINES if direction != "none" and "maddpg" in scores else ():
        if other in scores and len(scores["maddpg"]) > 1 and len(scores[other]) > 1:
            pair = {other: (signed(scores["maddpg"], direction), signed(scores[other], direction))}
            points, intervals = interval_estimates(pair, metrics.probability_of_improvement, reps, seed)
            low, high = intervals[other][:, 0] if intervals[other].ndim > 1 else intervals[other]
            runs = len(scores["maddpg"]) + len(scores[other])
            statistic = f"probability_of_improvement_over_{other}"
            rows.append(
                {
                    **base,
                    "algorithm": "maddpg",
                    "statistic": statistic,
                    "value": float(points[other]),
                    "low": low,
                    "high": high,
                    "runs": runs,
                }
            )
    return rows


def summarise(table: pd.DataFrame, reps: int, seed: int) -> pd.DataFrame:
    """:func:`task_rows` of every task and metric of the tidy table."""
    rows = []
    for (env_id, metric), task in table.groupby(["env_id", "metric"], sort=True):
        rows += task_rows(env_id, metric, run_scores(task), reps, seed)
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def role_returns(crossplay: pd.DataFrame) -> pd.DataFrame:
    """Each pairing's two role returns as rows ``env_id, team, seed, role, algorithm, opponent, value``: role
    ``<team>`` (the cross-play team, ``team_return``, played by ``team_algorithm``) and ``other`` (the other
    agents, ``other_return``, played by ``other_algorithm``)."""
    frames = []
    for metric, role, algorithm, opponent in (
        ("team_return", None, "team_algorithm", "other_algorithm"),
        ("other_return", "other", "other_algorithm", "team_algorithm"),
    ):
        rows = crossplay[crossplay.metric == metric]
        frames.append(
            pd.DataFrame(
                {
                    "env_id": rows.env_id,
                    "team": rows.team,
                    "seed": rows.seed,
                    "role": rows.team if role is None else role,
                    "algorithm": rows[algorithm],
                    "opponent": rows[opponent],
                    "value": rows.value.astype(float),
                }
            )
        )
    return pd.concat(frames, ignore_index=True)


def normalised_scores(crossplay: pd.DataFrame) -> pd.DataFrame:
    """The MADDPG paper's Figure 5 scores, per task, seed, role and algorithm: the role's return in each pairing
    of the seed rescaled to [0, 1] between its worst and best pairing (0.5 where all are equal), and averaged
    over the opponents the algorithm faced in the role (``benchmarks/reproduce.py``'s ``normalised_scores``)."""
    returns = role_returns(crossplay)
    keys = ["env_id", "team", "seed", "role"]
    low = returns.groupby(keys).value.transform("min")
    high = returns.groupby(keys).value.transform("max")
    span = (high - low).where(high > low)
    returns["score"] = ((returns.value - low) / span).fillna(0.5)
    scores = returns.groupby([*keys, "algorithm"], as_index=False).score.mean()
    return scores.rename(columns={"score": "value"})


def return_advantages(crossplay: pd.DataFrame, baseline: str) -> pd.DataFrame:
    """MADDPG's return in each role minus ``baseline``'s in the same role against the same opponent (the other
    team fixed), averaged over the opponents both faced: per task, seed and role."""
    returns = role_returns(crossplay)
    keys = ["env_id", "team", "seed", "role", "opponent"]
    table = returns.pivot_table(index=keys, columns="algorithm", values="value")
    if "maddpg" not in table or baseline not in table:
        return pd.DataFrame(columns=["env_id", "team", "seed", "role", "value"])
    difference = (table["maddpg"] - table[baseline]).dropna().rename("value").reset_index()
    return difference.groupby(["env_id", "team", "seed", "role"], as_index=False).value.mean()


def estimate_rows(base: dict, algo: str, values: np.ndarray, reps: int, seed: int) -> list[dict]:
    """The mean and IQM of one algorithm's ``(runs, 1)`` values, with intervals from two runs on."""
    if len(values) < 2:
        value = float(values.mean())
        return [
            {**base, "algorithm": algo, "statistic": statistic, "value": value, "runs": len(values)}
            for statistic in ("mean", "iqm")
        ]
    points, intervals = interval_estimates({algo: values}, mean_and_iqm, reps, seed)
    return [
        {
            **base,
            "algorithm": algo,
            "statistic": statistic,
            "value": points[algo][k],
            "low": intervals[algo][0, k],
            "high": intervals[algo][1, k],
            "runs": len(values),
        }
        for k, statistic in enumerate(("mean", "iqm"))
    ]


def summarise_crossplay(crossplay: pd.DataFrame, reps: int, seed: int) -> pd.DataFrame:
    """Per competitive task and role, over seeds: each algorithm's Figure 5 score (mean and IQM, with intervals)
    and MADDPG's probability of improvement over each baseline on it; and MADDPG's return advantage over each
    baseline in the role with the other team fixed (mean and IQM, with intervals; a positive one is MADDPG's)."""
    rows = []
    scores = normalised_scores(crossplay)
    for (env_id, team, role), group in scores.groupby(["env_id", "team", "role"], sort=True):
        base = {"env_id": env_id, "team": team, "role": role, "measure": "normalised_score"}
        by_algo = run_scores(group)
        for algo, values in by_algo.items():
            rows += estimate_rows(base, algo, values, reps, seed)
        for other in BASELINES:
            if "maddpg" in by_algo and other in by_algo and len(by_algo["maddpg"]) > 1 and len(by_algo[other]) > 1:
                pair = {other: (by_algo["maddpg"], by_algo[other])}
                points, intervals = interval_estimates(pair, metrics.probability_of_improvement, reps, seed)
                low, high = np.ravel(intervals[other])[:2]
                statistic = f"probability_of_improvement_over_{other}"
                runs = len(by_algo["maddpg"]) + len(by_algo[other])
                rows.append(
                    {**base, "algorithm": "maddpg", "statistic": statistic, "value": float(points[other])}
                    | {"low": low, "high": high, "runs": runs}
                )
    for other in BASELINES:
        advantages = return_advantages(crossplay, other)
        for (env_id, team, role), group in advantages.groupby(["env_id", "team", "role"], sort=True):
            base = {"env_id": env_id, "team": team, "role": role, "measure": f"return_advantage_over_{other}"}
            rows += estimate_rows(base, "maddpg", group.sort_values("seed").value.to_numpy(float)[:, None], reps, seed)
    return pd.DataFrame(rows, columns=CROSSPLAY_SUMMARY_COLUMNS)


def subplots(count: int, title: str) -> tuple[plt.Figure, list[plt.Axes]]:
    """A figure of ``count`` panels, three a row, with ``title`` above them."""
    columns = min(count, 3)
    rows = math.ceil(count / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.5 * columns, 3.6 * rows + 0.6), squeeze=False)
    for ax in axes.flat[count:]:
        ax.set_visible(False)
    fig.suptitle(textwrap.fill(title, 45 * columns, break_on_hyphens=False))
    return fig, list(axes.flat[:count])


def plot_profiles(table: pd.DataFrame, env_id: str, path: pathlib.Path, reps: int, seed: int) -> bool:
    """Performance profiles of every metric with a direction (the trained algorithms' runs); False: none."""
    trained = table[(table.env_id == env_id) & (table.algorithm != "random")]
    spread = trained.groupby("metric")["value"].agg(lambda values: values.max() > values.min())
    metric_names = [m for m in sorted(trained.metric.unique()) if better(m) != "none" and spread[m]]
    if not metric_names:  # no metric with a direction whose runs differ
        return False
    fig, axes = subplots(len(metric_names), f"{env_id}: performance profiles (95 % bootstrap bands)")
    for ax, metric in zip(axes, metric_names, strict=True):
        direction = better(metric)
        scores = run_scores(trained[trained.metric == metric])
        values = np.concatenate([s.ravel() for s in scores.values()])
        taus = np.linspace(values.min(), values.max(), 101)
        signed_scores = {algo: signed(s, direction) for algo, s in scores.items()}
        thresholds = signed(taus, direction)
        profile = lambda s, t=thresholds: rly.score_distributions(s, t)  # noqa: E731
        points, intervals = interval_estimates(signed_scores, profile, reps, seed)
        relation = "<" if direction == "lower" else ">"
        plot_utils.plot_performance_profiles(
            points,
            taus,
            performance_profile_cis=intervals,
            ax=ax,
            xlabel=f"{metric} (τ)",
            ylabel=f"fraction of runs with {relation} τ",
            labelsize="medium",
            ticklabelsize="small",
        )
        ax.set_title(f"{metric} ({direction} is better)", fontsize="medium")
        ax.legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def aligned_curves(curves: pd.DataFrame) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The steps every run of every algorithm has, and each algorithm's ``(runs, 1, steps)`` values."""
    tables = {
        algo: group.pivot_table(index="seed", columns="steps", values="value")
        for algo, group in curves.groupby("algorithm")
    }
    steps = sorted(set.intersection(*(set(t.dropna(axis=1).columns) for t in tables.values())))
    return np.array(steps), {algo: t[steps].to_numpy(float)[:, None, :] for algo, t in tables.items()}


def plot_curves(curves: pd.DataFrame, env_id: str, path: pathlib.Path, reps: int, seed: int) -> bool:
    """Sample-efficiency curves (IQM over seeds, 95 % intervals) of every curve metric with a direction;
    the ``eval`` source where the runs have one, else the binned training episodes. False: none."""
    of_task = curves[curves.env_id == env_id]
    source = "eval" if (of_task.source == "eval").any() else "monitor"
    of_task = of_task[of_task.source == source]
    metric_names = [m for m in sorted(of_task.metric.unique()) if better(m) != "none"]
    if not metric_names:
        return False
    label = "evaluations during training" if source == "eval" else "training episodes"
    fig, axes = subplots(len(metric_names), f"{env_id}: IQM over seeds of the {label} (95 % intervals)")
    for ax, metric in zip(axes, metric_names, strict=True):
        steps, scores = aligned_curves(of_task[of_task.metric == metric])
        if not len(steps):  # the runs share no step (other budgets): nothing to compare
            ax.set_title(f"{metric}: the runs share no step", fontsize="medium")
            continue
        iqm = lambda s: np.array([metrics.aggregate_iqm(s[..., k]) for k in range(s.shape[-1])])  # noqa: E731
        points, intervals = interval_estimates(scores, iqm, reps, seed)
        plot_utils.plot_sample_efficiency_curve(
            steps,
            points,
            intervals,
            algorithms=sorted(scores),
            ax=ax,
            xlabel="env steps",
            ylabel=f"{metric} ({better(metric)} is better)",
            labelsize="medium",
            ticklabelsize="small",
        )
        ax.set_title(metric, fontsize="medium")
        ax.legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("table", type=pathlib.Path, help="benchmark.py's benchmark.csv")
    parser.add_argument("--curves", type=pathlib.Path, help="its curves.csv (default: the one beside the table)")
    parser.add_argument("--crossplay", type=pathlib.Path, help="its crossplay.csv (default: the one beside the table)")
    parser.add_argument("--out", type=pathlib.Path, help="default: stats/ beside the table")
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap resamples (rliable's default: 50,000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the resampling")
    parser.add_argument("--no-figures", action="store_true")
    args = parser.parse_args(argv)
    out = args.out or args.table.parent / "stats"
    out.mkdir(parents=True, exist_ok=True)
    table = read_table(args.table)
    summary = summarise(table, args.reps, args.seed)
    write_text_atomically(out / "summary.csv", summary.to_csv(index=False))
    print(f"{out / 'summary.csv'}: {len(summary)} rows")
    crossplay_path = args.crossplay or args.table.with_name("crossplay.csv")
    if crossplay_path.exists():
        crossplay = read_table(crossplay_path, CROSSPLAY_REQUIRED)
        scores = normalised_scores(crossplay)
        write_text_atomically(out / "crossplay_scores.csv", scores.to_csv(index=False))
        crossplay_summary = summarise_crossplay(crossplay, args.reps, args.seed)
        write_text_atomically(out / "crossplay_summary.csv", crossplay_summary.to_csv(index=False))
        print(f"{out / 'crossplay_summary.csv'}: {len(crossplay_summary)} rows")
    if args.no_figures:
        return
    curves_path = args.curves or args.table.with_name("curves.csv")
    curves = read_table(curves_path, ("algorithm", "env_id", "seed", "source", "steps", "metric", "value"))
    for env_id in sorted(table.env_id.unique()):
        for kind, plot, data in (("profiles", plot_profiles, table), ("curves", plot_curves, curves)):
            path = out / figure_name(env_id, kind)
            if plot(data, env_id, path, args.reps, args.seed):
                print(path)


if __name__ == "__main__":
    main()
