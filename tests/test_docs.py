"""The documentation: Sphinx builds it without a warning, and every code block of README.md and docs/ runs.

The code blocks are found and run with Sybil, one test per document, in a fresh working directory:

- ``python`` blocks run as written, in one namespace per document (a block sees the names of
  the blocks before it) that starts with the names a page's snippets take for granted:
  ``MADDPG``, ``IDDPG``, ``gym`` (Gymnasium), ``np`` and ``th`` (torch);
- ``learn(total_timesteps)`` trains at most ``DOC_TIMESTEPS`` steps, and the evaluation
  callbacks it is given evaluate at least twice in them: the blocks' calls, arguments and
  results' shapes are what is tested, not what a full budget learns (the learning tests and
  the results pages are for that);
- ``bash`` blocks run in ``bash -e`` with this environment's scripts (``sb3-maddpg``) on the
  PATH. Training budgets written for a real run are shrunk so that the commands run in seconds
  (``-n``, ``--n-trials``, ``--eval-freq``, ... above the values in ``SHRUNK_OPTIONS`` are
  lowered to them): the command lines, options and file layout are what is tested;
- a block preceded by ``.. skip: next "reason"`` (reST) or ``<!-- skip: next "reason" -->``
  (Markdown) is skipped with that reason: installing packages, servers, hardware.

Documents whose blocks train for more than a few seconds are marked slow.
"""

from __future__ import annotations

import os
import pathlib
import re
import subprocess
import sys
import unittest

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

#: Options whose values set a run's length, and the most a documentation test runs.
SHRUNK_OPTIONS = {
    "-n": 1000,
    "--n-timesteps": 1000,
    "--n-trials": 2,
    "--n-evaluations": 2,
    "--eval-episodes": 5,
    # Multiples of 64: the MPE entries step 64 batched worlds, so checkpoints fall on whole vector steps.
    "--eval-freq": 512,
    "--save-freq": 512,
    "--load-checkpoint": 512,
    "--max-total-trials": 2,
}
#: The most env steps a ``learn`` call of a documentation block trains.
DOC_TIMESTEPS = 2_000
#: Documents whose blocks train for longer than a fast test should (CPU minutes in all).
SLOW_DOCUMENTS = {
    "README.md",
    "docs/index.rst",
    "docs/quickstart.rst",
    "docs/zoo.rst",
    "docs/extensions.rst",
    "docs/algorithms/iddpg.rst",
    "docs/examples.rst",
}


def shrink_budgets(command: str) -> str:
    """``command`` with each option of ``SHRUNK_OPTIONS`` lowered to its test value."""

    def lower(match: re.Match) -> str:
        option, value = match.group(1), int(match.group(2))
        return f"{option} {min(value, SHRUNK_OPTIONS[option])}"

    options = "|".join(re.escape(option) for option in sorted(SHRUNK_OPTIONS, key=len, reverse=True))
    command = re.sub(rf"(?<![\w-])({options})[ =](\d+)\b", lower, command)
    # A `train` without -n runs its YAML entry's budget: give it the test budget instead.
    lines = command.replace("\\\n", " ").split("\n")
    for i, line in enumerate(lines):
        if re.search(r"\bsb3-maddpg train\b", line) and not re.search(r"(?<![\w-])-n[ =]\d", line):
            lines[i] = re.sub(r"(\bsb3-maddpg train\b)", rf"\1 -n {SHRUNK_OPTIONS['-n']}", line)
        # A test has no screen: the human window's frame-rate cap (10 fps) would make each `enjoy` of -n 1000 steps
        # sleep 100 s (tests/test_human_render.py tests the window itself).
        if re.search(r"\bsb3-maddpg enjoy\b", line) and "--no-render" not in line:
            lines[i] = re.sub(r"(\bsb3-maddpg enjoy\b)", r"\1 --no-render", lines[i])
    return "\n".join(lines)


def cap_learning(monkeypatch) -> None:
    """``learn`` of SB3's algorithms trains at most ``DOC_TIMESTEPS`` steps; evaluation callbacks fire within them."""
    import stable_baselines3  # noqa: F401  (every SB3 algorithm, so each learn is found)
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.callbacks import CallbackList

    import sb3_maddpg  # noqa: F401

    for cls in {BaseAlgorithm, *_subclasses(BaseAlgorithm)}:
        if "learn" not in vars(cls):
            continue
        original = vars(cls)["learn"]

        def learn(self, total_timesteps, *args, _original=original, **kwargs):
            callbacks = kwargs.get("callback")
            for callback in callbacks.callbacks if isinstance(callbacks, CallbackList) else [callbacks]:
                if getattr(callback, "eval_freq", 0) > DOC_TIMESTEPS // 2:
                    callback.eval_freq = DOC_TIMESTEPS // 2
            return _original(self, min(int(total_timesteps), DOC_TIMESTEPS), *args, **kwargs)

        monkeypatch.setattr(cls, "learn", learn)


def _subclasses(cls: type) -> set[type]:
    return {sub for direct in cls.__subclasses__() for sub in (direct, *_subclasses(direct))}


def run_shell(example) -> None:
    command = shrink_budgets(example.parsed)
    env = dict(os.environ, PATH=f"{pathlib.Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    env.setdefault("MPLBACKEND", "Agg")
    result = subprocess.run(
        ["bash", "-e", "-c", command], capture_output=True, text=True, env=env, timeout=900, check=False
    )
    if result.returncode != 0:
        raise AssertionError(
            f"{command}\nexited with {result.returncode}:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
        )


def snippet_namespace() -> dict:
    import gymnasium as gym
    import numpy as np
    import torch as th

    from sb3_maddpg import IDDPG, MADDPG

    return dict(gym=gym, np=np, th=th, MADDPG=MADDPG, IDDPG=IDDPG)


def documents() -> list[str]:
    paths = [ROOT / "README.md", *sorted(DOCS.rglob("*.rst"))]
    return [str(path.relative_to(ROOT)) for path in paths if "_build" not in path.parts]


def parse(path: pathlib.Path):
    if path.suffix == ".md":
        from sybil.parsers.markdown import CodeBlockParser, PythonCodeBlockParser, SkipParser
    else:
        from sybil.parsers.rest import CodeBlockParser, PythonCodeBlockParser, SkipParser
    from sybil import Sybil

    parsers = [SkipParser(), PythonCodeBlockParser(), CodeBlockParser(language="bash", evaluator=run_shell)]
    return Sybil(parsers, path=str(path.parent)).parse(path)


def test_budgets_are_shrunk_only_where_they_are_larger():
    assert shrink_budgets("sb3-maddpg train -n 500000 --n-trials 50 --seed 3 -f logs") == (
        "sb3-maddpg train -n 1000 --n-trials 2 --seed 3 -f logs"
    )
    assert shrink_budgets("sb3-maddpg enjoy -n 100 --exp-id 1") == "sb3-maddpg enjoy --no-render -n 100 --exp-id 1"
    assert shrink_budgets("sb3-maddpg enjoy --no-render -n 5") == "sb3-maddpg enjoy --no-render -n 5"
    assert shrink_budgets("a --eval-freq=10000 --max-total-trials 100") == "a --eval-freq 512 --max-total-trials 2"
    continued = "sb3-maddpg train --env E \\\n    --preset paper"
    assert shrink_budgets(continued) == "sb3-maddpg train -n 1000 --env E      --preset paper"


def test_every_document_is_covered():
    assert "README.md" in documents() and "docs/quickstart.rst" in documents()
    assert set(documents()) >= SLOW_DOCUMENTS, SLOW_DOCUMENTS - set(documents())


@pytest.mark.parametrize(
    "document",
    [pytest.param(name, marks=[pytest.mark.slow] if name in SLOW_DOCUMENTS else []) for name in documents()],
)
def test_code_blocks_run(document, tmp_path, monkeypatch):
    pytest.importorskip("sybil")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    parsed = parse(ROOT / document)
    parsed.namespace.update(snippet_namespace())
    cap_learning(monkeypatch)
    for example in parsed.examples():
        try:
            example.evaluate()
        except unittest.SkipTest:  # a block after a skip directive
            continue


@pytest.mark.slow
def test_sphinx_builds_without_warnings(tmp_path):
    pytest.importorskip("sphinx")
    result = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr[-4000:]
