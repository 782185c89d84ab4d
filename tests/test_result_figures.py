"""The results pages' figures: every title and label inside the image.

A line of text cut by the image's edge leaves dark pixels on that edge; matplotlib's plots here
have a white margin all round, so any dark pixel on the border is something cut off.
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "_static" / "results"
sys.path.insert(0, str(ROOT / "benchmarks"))


def dark_border_pixels(path: pathlib.Path, border: int = 2) -> int:
    from PIL import Image

    pixels = np.asarray(Image.open(path).convert("L"))
    edges = [pixels[:, :border], pixels[:, -border:], pixels[:border, :], pixels[-border:, :]]
    return int(sum((edge < 200).sum() for edge in edges))


def learning_curve_figures() -> list[pathlib.Path]:
    """The plots of ``benchmarks/reproduce.py``: the PNGs beside a ``curves.csv``."""
    return sorted(png for curves in RESULTS.rglob("curves.csv") for png in curves.parent.glob("*.png"))


def test_a_long_title_is_wrapped_inside_the_figure(tmp_path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    reproduce = pytest.importorskip("reproduce")
    curves = [{"algo": "MADDPG", "timesteps": t, "return": -t / 1000} for t in (0, 1000, 2000)]
    name, env = "speaker_listener_simplex_td3_wide_batch1024", "sb3_maddpg/SimpleSpeakerListener-v0"
    title = f"{name}\n{env} {{'continuous_actions': False, 'max_cycles': 25}}"
    reproduce.plot(curves, {"return": -3.0}, "return", title, tmp_path / "return.png")
    assert dark_border_pixels(tmp_path / "return.png") == 0


def test_no_results_figure_is_cut_at_its_edges():
    figures = learning_curve_figures()
    assert len(figures) > 20, "the results figures were not found"
    cut = [str(path.relative_to(RESULTS)) for path in figures if dark_border_pixels(path)]
    assert not cut, f"text or lines cut at the image's edge (re-plot with reproduce.py --merge): {cut}"
