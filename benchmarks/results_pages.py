"""The results pages' tables, written from the benchmark's summary, so no figure in the docs drifts from its data.

    python benchmarks/results_pages.py            # rewrite the tables from docs/_static/results/benchmark/summary.csv
    python benchmarks/results_pages.py --check    # exit 1 where one differs
    python benchmarks/results_pages.py results/benchmark/stats/summary.csv   # from another summary

A page holds blocks between two reST comments, which this script finds and fills (the rest of the
page is left as it is)::

    .. begin benchmark table spread
    .. end benchmark table spread
    .. begin benchmark crossplay keep_away
    .. end benchmark crossplay keep_away

Each task's table (:data:`TABLES`) has at most six rows: MADDPG, IDDPG and MATD3 (the interquartile
mean over their seeds with its 95 % stratified-bootstrap interval, from ``benchmark_stats.py``'s
``summary.csv``), the random policy, and the figures of the MADDPG paper (Lowe, Wu, Tamar, Harb,
Abbeel and Mordatch, 2017, "Multi-Agent Actor-Critic for Mixed Cooperative-Competitive
Environments": MADDPG / DDPG) where it has one for a column; its last column is MADDPG's probability
of improvement over that row's algorithm on the table's first metric. Under the table, a "Where the
data came from" line from ``benchmark.csv`` beside the summary (the runs, the machines' matmul
speed, the median wall and CPU seconds of a trained run), and ``benchmark_stats.py``'s figures of
the task (``_common.figure_name``) where they are beside the summary. A competitive task's
``crossplay`` block is the table of the paper's Figure 5 normalised scores per role from
``crossplay_summary.csv`` beside the summary.

The benchmark's data lands task by task, so a task without rows (or without cross-play rows) gets
one line saying so, with the command that runs it; without a summary at the default place, every
task is such a line. ``README.md``'s table (between ``<!-- begin benchmark table readme -->`` and
``<!-- end benchmark table readme -->``) has a row per task: its first metric, MADDPG's and IDDPG's
IQM with its interval, and the paper's figure.

Blocks whose markers are not in their page are skipped (listed); ``--check`` writes nothing, and
exits 1 and names each page (or ``README.md``) whose blocks differ (``tests/test_benchmark.py``
runs it on the docs' own summary).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import re
import sys
from dataclasses import dataclass, field

import pandas as pd
from _common import better, figure_name, write_text_atomically

#: Metrics that are fractions of episodes (or of agents), shown as percentages.
RATES = {
    "is_success",
    "success",
    "target_reached",
    "target_touched",
    "target_touched_ever",
    "target_nearest",
    "good_success",
    "adversary_success",
    "bob_accuracy",
    "eve_accuracy",
    "occupied_landmarks",
    "coverage",
    "on_contour",
    "inside",
}
#: The summary of the benchmark the docs show (``benchmark_stats.py --out docs/_static/results/benchmark``);
#: ``benchmark.csv``, ``crossplay_summary.csv`` and the figures are beside it.
SUMMARY = pathlib.Path("docs/_static/results/benchmark/summary.csv")
SUMMARY_COLUMNS = ["env_id", "metric", "better", "algorithm", "statistic", "value", "low", "high", "runs"]
CROSSPLAY_COLUMNS = ["env_id", "team", "role", "measure", "algorithm", "statistic", "value", "low", "high", "runs"]
RUN_COLUMNS = ["algorithm", "env_id", "seed", "steps", "updates", "wall_s", "cpu_s", "matmul_gflops"]
README = pathlib.Path("README.md")
ROWS = {"maddpg": "MADDPG", "iddpg": "IDDPG", "matd3": "MATD3", "random": "random"}
BASELINES = ("iddpg", "matd3")
PAPER = "the paper (MADDPG / DDPG)"
#: The figures of a task, in the order shown: what each shows.
FIGURES = {
    "curves": "sample-efficiency curves: the IQM over seeds of the learning-curve evaluations (95 % intervals)",
    "profiles": "performance profiles of the final models' held-out episodes (95 % bootstrap bands)",
}
#: The command that runs the benchmark on a task (``{env_id}``), then its statistics and these pages.
COMMAND = (
    "python benchmarks/benchmark.py --envs {env_id} --jobs 2 --out results/benchmark",
    "python benchmarks/benchmark_stats.py results/benchmark/benchmark.csv --out docs/_static/results/benchmark",
    "python benchmarks/results_pages.py",
)


@dataclass(frozen=True)
class Table:
    """One task's table: where it goes, its columns and the paper's figures for them.

    :param name: the name in the page's markers
    :param page: the page, relative to the repository root
    :param env_id: the task's env id in the summary
    :param title: the task's name in the caption
    :param metrics: the columns; the first is the one of the probabilities of improvement and of README.md
    :param paper: the paper's figures (MADDPG / DDPG, as it gives them) by metric; a note on how they read
    :param crossplay: the cross-play's roles (``role`` in ``crossplay_summary.csv``: the team of
        ``benchmark.CROSSPLAY_TEAMS``, ``other``) by their names in the table, for a competitive task (which has a
        ``crossplay`` block); empty for the others
    """

    name: str
    page: str
    env_id: str
    title: str
    metrics: tuple[str, ...]
    paper: dict[str, str] = field(default_factory=dict)
    crossplay: dict[str, str] = field(default_factory=dict)


#: The figures of the paper, as docs/results/notes and the design notes' references give them.
TABLES = [
    Table(
        "speaker_listener",
        "docs/results/speaker_listener.rst",
        "sb3_maddpg/SimpleSpeakerListener-v0",
        "Cooperative communication",
        ("target_touched", "target_distance", "target_nearest", "return"),
        # The paper's "reaches the target" in the contact reading of docs/results/notes/speaker_listener.rst.
        {"target_touched": "84.0 % / 32.0 %", "target_distance": "0.133 / 0.456"},
    ),
    Table(
        "spread",
        "docs/results/spread.rst",
        "sb3_maddpg/SimpleSpread-v0",
        "Cooperative navigation",
        ("landmark_distance_mean", "collisions", "occupied_landmarks", "return"),
        {"landmark_distance_mean": "1.767 / 1.858", "collisions": "0.209 / 0.375"},
    ),
    Table(
        "keep_away",
        "docs/results/keep_away.rst",
        "sb3_maddpg/SimplePush-v0",
        "Keep-away",
        ("return", "agent_goal_distance_mean", "adversary_goal_distance_mean"),
        crossplay={"adversary": "the adversary", "other": "the good agent"},
    ),
    Table(
        "adversary",
        "docs/results/adversary.rst",
        "sb3_maddpg/SimpleAdversary-v0",
        "Physical deception",
        ("good_success", "adversary_success", "return"),
        {"good_success": "94.4 % / 92.3 %", "adversary_success": "39.2 % / 57.9 %"},
        crossplay={"adversary": "the adversary", "other": "the good agents"},
    ),
    Table(
        "tag",
        "docs/results/tag.rst",
        "sb3_maddpg/SimpleTag-v0",
        "Predator-prey",
        ("return", "touches"),
        crossplay={"adversary": "the predators", "other": "the prey"},
    ),
    Table(
        "crypto",
        "docs/results/crypto.rst",
        "sb3_maddpg/SimpleCrypto-v0",
        "Covert communication",
        ("return", "bob_accuracy", "eve_accuracy"),
        crossplay={"eve": "Eve", "other": "Alice and Bob"},
    ),
    Table(
        "tracing",
        "docs/results/drawing.rst",
        "sb3_maddpg/ImageTracing-v0",
        "Image tracing",
        ("return", "coverage", "on_contour"),
    ),
    Table("filling", "docs/results/drawing.rst", "sb3_maddpg/ImageFilling-v0", "Image filling", ("return", "inside")),
    Table(
        "pressureplate_4p",
        "docs/results/pressureplate.rst",
        "sb3_maddpg/PressurePlate-linear-4p-v0",
        "PressurePlate, linear, 4 agents",
        ("success", "furthest_room", "episode_length", "return"),
    ),
    Table(
        "pressureplate_timed",
        "docs/results/pressureplate.rst",
        "sb3_maddpg/PressurePlateTimed-v0",
        "PressurePlate, timed plates",
        ("success", "doors_passed", "episode_length", "return"),
    ),
    Table("rover", "docs/results/rover.rst", "sb3_maddpg/RoverDomain-v0", "Rover domain", ("pois_observed", "return")),
]


@dataclass(frozen=True)
class Data:
    """What the blocks are written from: the summary and the files beside it (empty tables where absent).

    :param summary: ``benchmark_stats.py``'s ``summary.csv``
    :param runs: ``benchmark.py``'s ``benchmark.csv`` beside it (or in the folder above it)
    :param crossplay: ``crossplay_summary.csv`` beside it
    :param folder: the summary's folder, where the figures are
    """

    summary: pd.DataFrame
    runs: pd.DataFrame
    crossplay: pd.DataFrame
    folder: pathlib.Path

    @classmethod
    def read(cls, summary_path: pathlib.Path) -> Data:
        folder = summary_path.parent

        def table(path: pathlib.Path, columns: list[str]) -> pd.DataFrame:
            return pd.read_csv(path) if path.exists() else pd.DataFrame(columns=columns)

        runs = folder / "benchmark.csv"
        runs = runs if runs.exists() else folder.parent / "benchmark.csv"  # benchmark_stats.py's default: stats/
        return cls(
            table(summary_path, SUMMARY_COLUMNS),
            table(runs, [*RUN_COLUMNS, "episodes"]),
            table(folder / "crossplay_summary.csv", CROSSPLAY_COLUMNS),
            folder,
        )


def number(metric: str, value: float) -> str:
    """A rate as a percentage, other values with three decimals (one from 100 up)."""
    if metric in RATES:
        return f"{100 * value:.1f} %"
    return f"{value:.1f}" if abs(value) >= 100 else f"{value:.3f}"


def estimate(metric: str, value: float, low: float, high: float, statistic: str = "iqm") -> str:
    """A value with its interval (a probability with two decimals); the value alone where it has none."""
    if statistic.startswith("probability"):
        return f"{value:.2f} [{low:.2f}, {high:.2f}]"
    if pd.isna(low):
        return number(metric, value)
    return f"{number(metric, value)} [{number(metric, low)}, {number(metric, high)}]"


def cell(summary: pd.DataFrame, algorithm: str, metric: str, statistic: str = "iqm") -> str:
    """The IQM with its interval (one run: its value), or ``--`` where the summary has none."""
    row = summary[(summary.algorithm == algorithm) & (summary.metric == metric) & (summary.statistic == statistic)]
    if row.empty:
        return "--"
    value, low, high = row.iloc[0][["value", "low", "high"]]
    return estimate(metric, value, low, high, statistic)


def heading(metric: str) -> str:
    """A column's heading: the metric and which way it is better (``_common.DIRECTIONS``)."""
    direction = better(metric)
    return f"{metric} (no direction)" if direction == "none" else f"{metric} ({direction} is better)"


def seed_counts(rows: pd.DataFrame) -> str:
    """``"5"`` or ``"4 or 5"``: the trained algorithms' numbers of runs in summary rows."""
    trained = rows[(rows.algorithm != "random") & (rows.statistic == "iqm")]
    return " or ".join(map(str, sorted({int(runs) for runs in trained.runs})))


def list_table(caption: str, rows: list[list[str]]) -> list[str]:
    """A reST ``list-table`` whose first row is its header."""
    lines = [f".. list-table:: {caption}", "   :header-rows: 1", ""]
    for row in rows:
        lines += [f"   * - {row[0]}", *(f"     - {value}" for value in row[1:])]
    return lines


def not_run(what: str, env_id: str) -> list[str]:
    """The line of a task without data: what has not run, and the commands that run it."""
    commands = "``, then ``".join(COMMAND).format(env_id=env_id)
    return [f"The benchmark has not run {what} yet; to run it and write this block: ``{commands}``."]


def span(values: pd.Series) -> str:
    """``"832,000"``, or ``"800,000 to 832,000"`` where the values differ."""
    low, high = values.astype(float).min(), values.astype(float).max()
    return f"{low:,.0f}" if low == high else f"{low:,.0f} to {high:,.0f}"


def runs_line(table: Table, data: Data) -> list[str]:
    """Where the data came from: the runs, their budget and held-out episodes, the machines' matmul speed and a
    trained run's median wall and CPU seconds, from ``benchmark.csv``."""
    runs = data.runs[data.runs.env_id == table.env_id].drop_duplicates(["algorithm", "seed"])
    if runs.empty:
        return ["Where the data came from: no ``benchmark.csv`` beside the summary has this task's runs."]
    counts = runs.algorithm.value_counts()
    per_algorithm = ", ".join(f"{ROWS.get(algo, algo)} {counts[algo]}" for algo in ROWS if algo in counts)
    trained = runs[runs.algorithm != "random"]
    speed = runs.matmul_gflops.astype(float)
    line = f"Where the data came from: {len(runs)} runs in ``benchmark.csv`` ({per_algorithm})"
    if "episodes" in runs and runs.episodes.notna().any():
        line += f", each evaluated on {span(runs.episodes.dropna())} held-out episodes"
    speeds = (
        f"{speed.min():.1f}"
        if f"{speed.min():.1f}" == f"{speed.max():.1f}"
        else f"{speed.min():.1f} to {speed.max():.1f}"
    )
    line += f", on machines whose float32 matmul (one thread) ran at {speeds} GFLOP/s"
    if not trained.empty:
        wall, cpu = trained.wall_s.astype(float).median(), trained.cpu_s.astype(float).median()
        line += (
            f"; a trained run: {span(trained.steps)} env steps, {span(trained.updates)} updates, "
            f"{wall:,.0f} s of wall time and {cpu:,.0f} s of CPU time (medians)"
        )
    return [line + "."]


def figures(table: Table, data: Data, page: pathlib.Path) -> list[str]:
    """``benchmark_stats.py``'s figures of the task that are beside the summary, linked from ``page``."""
    lines = []
    for kind, caption in FIGURES.items():
        path = data.folder / figure_name(table.env_id, kind)
        if path.exists():
            link = pathlib.Path(os.path.relpath(path.resolve(), page.resolve().parent)).as_posix()
            lines += ["", f".. figure:: {link}", f"   :alt: {table.title}: {kind}", "", f"   {table.title}: {caption}."]
    return lines


def table_text(table: Table, data: Data, page: pathlib.Path) -> str:
    """The task's block in ``page``: its reST ``list-table`` from its rows of the summary, where its runs came
    from and its figures; or, without rows, the line that says so."""
    of_task = data.summary[data.summary.env_id == table.env_id]
    if of_task.empty:
        return "\n".join(["", *not_run("on this task", table.env_id), ""]) + "\n"
    headline = table.metrics[0]
    header = ["policy", *map(heading, table.metrics), f"P(MADDPG better), {headline}"]
    rows = [header]
    for algorithm, label in ROWS.items():
        if (of_task.algorithm == algorithm).any():
            poi = cell(of_task, "maddpg", headline, f"probability_of_improvement_over_{algorithm}")
            rows.append([label, *(cell(of_task, algorithm, m) for m in table.metrics), poi])
    if table.paper:
        rows.append([PAPER, *(table.paper.get(m, "--") for m in table.metrics), "--"])
    caption = (
        f"{table.title} ({table.env_id}): the interquartile mean over {seed_counts(of_task)} seeds "
        "[95 % stratified-bootstrap interval]; random: one run"
    )
    lines = [*list_table(caption, rows), "", *runs_line(table, data), *figures(table, data, page)]
    return "\n".join(["", *lines, ""]) + "\n"


def crossplay_text(table: Table, data: Data) -> str:
    """The task's cross-play block: per role, each algorithm's Figure 5 normalised score (IQM over seeds, with its
    interval) and MADDPG's probability of improvement over IDDPG and MATD3 on it; or the line that says none ran."""
    rows = data.crossplay[(data.crossplay.env_id == table.env_id) & (data.crossplay.measure == "normalised_score")]
    if rows.empty:
        return "\n".join(["", *not_run("the cross-play of this task", table.env_id), ""]) + "\n"
    trained = [algo for algo in ROWS if algo != "random"]
    body = [["role", *(ROWS[a] for a in trained), *(f"P(MADDPG better than {ROWS[b]})" for b in BASELINES)]]
    for role, of_role in rows.assign(metric="score").groupby("role", sort=False):
        scores = [cell(of_role, algo, "score") for algo in trained]
        pois = [cell(of_role, "maddpg", "score", f"probability_of_improvement_over_{b}") for b in BASELINES]
        body.append([f"{table.crossplay.get(role, role)} (``{role}``)", *scores, *pois])
    caption = (
        f"{table.title} ({table.env_id}), cross-play: the MADDPG paper's Figure 5 normalised score of each role "
        "(per seed, the role's return in each pairing rescaled between its worst, 0, and best, 1, pairing of the "
        f"seed, averaged over the opponents faced); the interquartile mean over {seed_counts(rows)} seeds "
        "[95 % stratified-bootstrap interval]"
    )
    return "\n".join(["", *list_table(caption, body), ""]) + "\n"


def readme_text(data: Data) -> str:
    """README.md's table: a row per task with its first metric, MADDPG's and IDDPG's IQM and the paper's figure."""
    lines = ["", f"| task | metric | MADDPG | IDDPG | {PAPER} |", "|---|---|---|---|---|"]
    for table in TABLES:
        metric = table.metrics[0]
        of_task = data.summary[data.summary.env_id == table.env_id]
        paper = table.paper.get(metric, "--")
        if of_task.empty:
            cells = ["not run yet", "not run yet"]
        else:
            cells = [cell(of_task, algo, metric) for algo in ("maddpg", "iddpg")]
        task = f"{table.title} (`{table.env_id}`)"
        lines.append(f"| {task} | {heading(metric)} | {' | '.join(cells)} | {paper} |")
    lines += [
        "",
        "The interquartile mean over the training seeds [95 % stratified-bootstrap interval] of the final models",
        f"on the held-out episodes, written by `benchmarks/results_pages.py` from `{SUMMARY.as_posix()}`.",
        "",
    ]
    return "\n".join(lines)


def markers(name: str, kind: str = "table") -> re.Pattern:
    """The page's text between the markers of block ``name`` (group 2), with the markers (groups 1 and 3)."""
    return re.compile(
        rf"(^\.\. begin benchmark {kind} {name}\b[^\n]*\n)(.*?)(^\.\. end benchmark {kind} {name}\b)", re.M | re.S
    )


#: README.md's markers (HTML comments, which Markdown does not show).
README_MARKERS = re.compile(
    r"(^<!-- begin benchmark table readme\b[^\n]*\n)(.*?)(^<!-- end benchmark table readme\b)", re.M | re.S
)


def blocks(page: str) -> list[tuple[str, re.Pattern, object]]:
    """The blocks a page may hold: a label, their markers, and what writes them (from a :class:`Data`)."""
    if page == README.as_posix():
        return [("readme", README_MARKERS, readme_text)]
    found = []
    for table in (table for table in TABLES if table.page == page):
        found.append((table.name, markers(table.name), lambda data, path, t=table: table_text(t, data, path)))
        if table.crossplay:
            writer = lambda data, path, t=table: crossplay_text(t, data)  # noqa: E731
            found.append((f"{table.name} (cross-play)", markers(table.name, "crossplay"), writer))
    return found


def update_pages(data: Data, root: pathlib.Path, check: bool) -> list[str]:
    """Write (or, with ``check``, compare) every block whose markers are in its page; the pages that differ."""
    differing, skipped = [], []
    for page in [*dict.fromkeys(table.page for table in TABLES), README.as_posix()]:
        path = root / page
        text = path.read_text() if path.exists() else ""
        new = text
        for label, pattern, write in blocks(page):
            if pattern.search(new) is None:
                skipped.append(label)
                continue
            replacement = write(data) if page == README.as_posix() else write(data, path)
            new = pattern.sub(lambda match, r=replacement: match.group(1) + r + match.group(3), new)
        if new != text:
            differing.append(page)
            if not check:
                write_text_atomically(path, new)
    if skipped:
        print(f"no markers in their pages (skipped): {', '.join(skipped)}")
    return differing


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("summary", type=pathlib.Path, nargs="?", help=f"default: --root's {SUMMARY}")
    parser.add_argument("--root", type=pathlib.Path, default=pathlib.Path(__file__).resolve().parents[1])
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 where a page's block differs")
    args = parser.parse_args(argv)
    summary_path = args.summary or args.root / SUMMARY
    if args.summary is not None and not summary_path.exists():
        raise SystemExit(f"No summary at {summary_path}: run benchmarks/benchmark_stats.py first (see its docstring).")
    if not summary_path.exists():
        print(f"no summary at {summary_path} yet: every task's block says the benchmark has not run on it")
    differing = update_pages(Data.read(summary_path), args.root, args.check)
    argv_summary = [str(args.summary)] if args.summary else []
    for page in differing:
        if args.check:
            print(
                f"{page}: its benchmark blocks differ from what benchmarks/results_pages.py writes from "
                f"{summary_path}; run `{' '.join(['python benchmarks/results_pages.py', *argv_summary])}` to "
                "rewrite them",
                file=sys.stderr,
            )
        else:
            print(f"{page}: rewritten")
    return 1 if args.check and differing else 0


if __name__ == "__main__":
    sys.exit(main())
