"""The results pages' tables, written from the benchmark's summary, so no figure in the docs drifts from its data.

    python benchmarks/results_pages.py            # rewrite the tables from docs/_static/results/benchmark/summary.csv
    python benchmarks/results_pages.py --check    # exit 1 where one differs
    python benchmarks/results_pages.py results/benchmark/stats/summary.csv   # from another summary

A page holds a table between two reST comments, which this script finds and fills (the rest of
the page is left as it is)::

    .. begin benchmark table spread
    .. end benchmark table spread

Each task's table (:data:`TABLES`) has at most six rows: MADDPG, IDDPG and MATD3 (the interquartile
mean over their seeds with its 95 % stratified-bootstrap interval, from ``benchmark_stats.py``'s
``summary.csv``), the random policy, and the figures of the MADDPG paper (Lowe, Wu, Tamar, Harb,
Abbeel and Mordatch, 2017, "Multi-Agent Actor-Critic for Mixed Cooperative-Competitive
Environments": MADDPG / DDPG) where it has one for a column; its last column is MADDPG's probability
of improvement over that row's algorithm on the table's first metric. Tables whose markers are not
in their page are skipped (listed); ``--check`` exits 1 and names each page whose table differs
(``tests/test_benchmark.py`` runs it on the docs' own summary once the benchmark's data is there).
"""

from __future__ import annotations

import argparse
import pathlib
import re
import sys
from dataclasses import dataclass, field

import pandas as pd
from _common import better, write_text_atomically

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
#: The summary of the benchmark the docs show (``benchmark_stats.py --out docs/_static/results/benchmark``).
SUMMARY = pathlib.Path("docs/_static/results/benchmark/summary.csv")
ROWS = {"maddpg": "MADDPG", "iddpg": "IDDPG", "matd3": "MATD3", "random": "random"}
PAPER = "the paper (MADDPG / DDPG)"


@dataclass(frozen=True)
class Table:
    """One task's table: where it goes, its columns and the paper's figures for them.

    :param name: the name in the page's markers
    :param page: the page, relative to the repository root
    :param env_id: the task's env id in the summary
    :param title: the task's name in the caption
    :param metrics: the columns; the first is the one of the probabilities of improvement
    :param paper: the paper's figures (MADDPG / DDPG, as it gives them) by metric; a note on how they read
    """

    name: str
    page: str
    env_id: str
    title: str
    metrics: tuple[str, ...]
    paper: dict[str, str] = field(default_factory=dict)


#: The figures of the paper, as docs/results and the design notes' references give them.
TABLES = [
    Table(
        "speaker_listener",
        "docs/results/speaker_listener.rst",
        "sb3_maddpg/SimpleSpeakerListener-v0",
        "Cooperative communication",
        ("target_touched", "target_distance", "target_nearest", "return"),
        # The paper's "reaches the target" in the contact reading of docs/results/speaker_listener.rst.
        {"target_touched": "84.0 % / 32.0 %", "target_distance": "0.133 / 0.456"},
    ),
    Table(
        "spread",
        "docs/results/mpe.rst",
        "sb3_maddpg/SimpleSpread-v0",
        "Cooperative navigation",
        ("landmark_distance_mean", "collisions", "occupied_landmarks", "return"),
        {"landmark_distance_mean": "1.767 / 1.858", "collisions": "0.209 / 0.375"},
    ),
    Table(
        "keep_away",
        "docs/results/mpe.rst",
        "sb3_maddpg/SimplePush-v0",
        "Keep-away",
        ("return", "agent_goal_distance_mean", "adversary_goal_distance_mean"),
    ),
    Table(
        "adversary",
        "docs/results/mpe.rst",
        "sb3_maddpg/SimpleAdversary-v0",
        "Physical deception",
        ("good_success", "adversary_success", "return"),
        {"good_success": "94.4 % / 92.3 %", "adversary_success": "39.2 % / 57.9 %"},
    ),
    Table("tag", "docs/results/mpe.rst", "sb3_maddpg/SimpleTag-v0", "Predator-prey", ("return", "touches")),
    Table(
        "crypto",
        "docs/results/mpe.rst",
        "sb3_maddpg/SimpleCrypto-v0",
        "Covert communication",
        ("return", "bob_accuracy", "eve_accuracy"),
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


def number(metric: str, value: float) -> str:
    """A rate as a percentage, other values with three decimals (one from 100 up)."""
    if metric in RATES:
        return f"{100 * value:.1f} %"
    return f"{value:.1f}" if abs(value) >= 100 else f"{value:.3f}"


def cell(summary: pd.DataFrame, algorithm: str, metric: str, statistic: str = "iqm") -> str:
    """The IQM with its interval (one run: its value), or ``--`` where the summary has none."""
    row = summary[(summary.algorithm == algorithm) & (summary.metric == metric) & (summary.statistic == statistic)]
    if row.empty:
        return "--"
    value, low, high = row.iloc[0][["value", "low", "high"]]
    if statistic.startswith("probability"):
        return f"{value:.2f} [{low:.2f}, {high:.2f}]"
    return (
        number(metric, value)
        if pd.isna(low)
        else f"{number(metric, value)} [{number(metric, low)}, {number(metric, high)}]"
    )


def table_text(table: Table, summary: pd.DataFrame) -> str:
    """The reST ``list-table`` of one task from its rows of the summary."""
    of_task = summary[summary.env_id == table.env_id]
    if of_task.empty:
        raise SystemExit(f"The summary has no rows of {table.env_id} (table {table.name}): run the benchmark on it.")
    seeds = sorted({int(runs) for runs in of_task[(of_task.algorithm != "random") & (of_task.statistic == "iqm")].runs})
    headline = table.metrics[0]
    header = ["policy", *(f"{m} ({better(m)} is better)" for m in table.metrics), f"P(MADDPG better), {headline}"]
    rows = []
    for algorithm, label in ROWS.items():
        if (of_task.algorithm == algorithm).any():
            poi = cell(of_task, "maddpg", headline, f"probability_of_improvement_over_{algorithm}")
            rows.append([label, *(cell(of_task, algorithm, m) for m in table.metrics), poi])
    if table.paper:
        rows.append([PAPER, *(table.paper.get(m, "--") for m in table.metrics), "--"])
    caption = (
        f"{table.title} ({table.env_id}): the interquartile mean over {' or '.join(map(str, seeds))} seeds "
        "[95 % stratified-bootstrap interval]; random: one run"
    )
    lines = [f".. list-table:: {caption}", "   :header-rows: 1", ""]
    for row in [header, *rows]:
        lines += [f"   * - {row[0]}", *(f"     - {value}" for value in row[1:])]
    return "\n".join(["", *lines, ""]) + "\n"


def markers(name: str) -> re.Pattern:
    """The page's text between the markers of table ``name`` (group 2), with the markers (groups 1 and 3)."""
    return re.compile(
        rf"(^\.\. begin benchmark table {name}\b[^\n]*\n)(.*?)(^\.\. end benchmark table {name}\b)", re.M | re.S
    )


def update_pages(summary: pd.DataFrame, root: pathlib.Path, check: bool) -> list[str]:
    """Write (or, with ``check``, compare) every table whose markers are in its page; the pages that differ."""
    differing, skipped = [], []
    for page in dict.fromkeys(table.page for table in TABLES):
        path = root / page
        text = path.read_text() if path.exists() else ""
        new = text
        for table in (table for table in TABLES if table.page == page):
            if markers(table.name).search(new) is None:
                skipped.append(table.name)
                continue
            replacement = table_text(table, summary)
            new = markers(table.name).sub(lambda match, r=replacement: match.group(1) + r + match.group(3), new)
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
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 where a page's table differs")
    args = parser.parse_args(argv)
    summary_path = args.summary or args.root / SUMMARY
    if not summary_path.exists():
        raise SystemExit(f"No summary at {summary_path}: run benchmarks/benchmark_stats.py first (see its docstring).")
    differing = update_pages(pd.read_csv(summary_path), args.root, args.check)
    for page in differing:
        if args.check:
            print(
                f"{page}: its benchmark table differs from what benchmarks/results_pages.py writes from "
                f"{summary_path}; run `python benchmarks/results_pages.py {args.summary or ''}` to rewrite it",
                file=sys.stderr,
            )
        else:
            print(f"{page}: rewritten")
    return 1 if args.check and differing else 0


if __name__ == "__main__":
    sys.exit(main())
