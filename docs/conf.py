"""Sphinx configuration of the sb3-maddpg documentation (the SB3 convention: reST + autodoc)."""

import os
import pathlib
import socket
import sys
from urllib.parse import urlparse

import sb3_maddpg

# The local extension of _ext/: every parameter described, no private ones in signatures.
sys.path.insert(0, str(pathlib.Path(__file__).parent / "_ext"))

project = "sb3-maddpg"
author = "the sb3-maddpg developers"
# The holder and year of LICENSE.
copyright = "2026, the sb3-maddpg developers"
release = sb3_maddpg.__version__
version = release
# myst_parser: the changelog page includes CHANGELOG.md. sphinx_copybutton: a copy button on
# every code block, which leaves out the ``>>>`` and ``$`` prompts (as SB3's docs do).
extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "sphinx.ext.intersphinx",
    "sphinx.ext.mathjax",
    "sphinx_copybutton",
    "myst_parser",
    "parameters",
]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
# Files whose names start with an underscore are fragments that pages include, not pages.
exclude_patterns = ["_build", "**/_*.rst", "_*.rst"]
nitpicky = False
copybutton_prompt_text = r">>> |\.\.\. |\$ "
copybutton_prompt_is_regexp = True

# SB3's theme. The navigation sidebar stays on screen while the page scrolls.
html_theme = "sphinx_rtd_theme"
html_theme_options = {"sticky_navigation": True, "navigation_depth": 3, "collapse_navigation": False}
html_static_path = ["_static"]
# Tables whose cells wrap, and a text column that uses the width of the window (layout.css).
html_css_files = ["css/layout.css"]
html_title = f"sb3-maddpg {release} documentation"

# Links into the documentation of the libraries this package extends.
INTERSPHINX = {
    "stable_baselines3": ("https://stable-baselines3.readthedocs.io/en/master/", None),
    "gymnasium": ("https://gymnasium.farama.org/", None),
    "pettingzoo": ("https://pettingzoo.farama.org/", None),
    "python": ("https://docs.python.org/3/", None),
}
intersphinx_timeout = 10


def _reachable(url: str, timeout: float = 3.0) -> bool:
    try:
        socket.create_connection((urlparse(url).hostname, 443), timeout=timeout).close()
        return True
    except OSError:
        return False


# Sphinx warns (an error under -W) when it cannot fetch an inventory. Without a network, or with
# SB3_MADDPG_DOCS_OFFLINE=1, the references to those libraries render as plain code instead of links.
if os.environ.get("SB3_MADDPG_DOCS_OFFLINE") == "1":
    intersphinx_mapping = {}
else:
    intersphinx_mapping = {name: entry for name, entry in INTERSPHINX.items() if _reachable(entry[0])}
