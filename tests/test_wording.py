"""The source documents are cited by title and authors (docs/bibliography.rst), never as "the seed"."""

import os
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
TEXT_SUFFIXES = {".py", ".rst", ".md", ".yml", ".yaml", ".cfg", ".toml", ".txt", ".ini"}
SKIPPED_DIRS = {".git", ".venv", "_build", "node_modules", "__pycache__", ".nox", "build", "dist"}

# Phrases that name a source document "seed"; an RNG seed ("the seed is kept", "four seeds") passes.
OLD_WORDING = re.compile(
    "|".join(
        [
            r"\bseed (?:report|paper|document|text)s?\b",
            r"\bseed 00\d\b",
            r"\bthe seed['\u2019]s\b",
            r"\bthe seeds['\u2019]",
            r"\b(?:rover|drawing|timed-plate|pressureplate|tutorial|maddpg) seed\b",
            r"\bthe seed (?:does|do|used|uses|gives|writes|lists|proposes|trains|took|tries|pretrains|says)\b",
            r"\b(?:deviations from|unspecified in) the seed\b",
            r"\(the seed\)",
            r"\bseeds/\d{3}",
            r"project's REFERENCES\b",
        ]
    ),
    re.IGNORECASE,
)


def text_files(root: pathlib.Path):
    for folder, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d not in SKIPPED_DIRS and not d.endswith(".egg-info"))
        for name in sorted(files):
            if pathlib.Path(name).suffix in TEXT_SUFFIXES:
                yield pathlib.Path(folder) / name


def old_wording(root: pathlib.Path) -> list[str]:
    hits = []
    for path in text_files(root):
        if path.resolve() == pathlib.Path(__file__).resolve():
            continue
        for number, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if OLD_WORDING.search(line):
                hits.append(f"{path.relative_to(root)}:{number}: {line.strip()}")
    return hits


def test_no_document_is_called_the_seed():
    hits = old_wording(ROOT)
    assert not hits, "cite the work by title and authors (docs/bibliography.rst):\n" + "\n".join(hits)


@pytest.mark.parametrize(
    "line",
    [
        "The seed report's timed PressurePlate variant",
        "Collaborative drawing (seed 001).",
        "the seed's 20 agents",
        "The rover seed's critic",
        "Deviations from the seed",
        "the seed does not say",
    ],
)
def test_the_old_wording_is_caught(tmp_path, line):
    (tmp_path / "module.py").write_text(f'"""{line}"""\n')
    assert old_wording(tmp_path)


@pytest.mark.parametrize("line", ["reset with seed + k", "over four seeds", "the seed is kept for the next reset"])
def test_rng_seeds_pass(tmp_path, line):
    (tmp_path / "notes.md").write_text(line + "\n")
    assert not old_wording(tmp_path)
