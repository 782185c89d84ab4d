"""Sphinx configuration of the sb3-maddpg documentation (the SB3 convention: reST + autodoc)."""

import os
import socket
from urllib.parse import urlparse

import sb3_maddpg

project = "sb3-maddpg"
author = "the sb3-maddpg developers"
release = sb3_maddpg.__version__
# myst_parser: the changelog page includes CHANGELOG.md.
extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "sphinx.ext.intersphinx",
    "myst_parser",
]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
exclude_patterns = ["_build"]
html_theme = "alabaster"
nitpicky = False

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
