"""Sphinx configuration of the sb3-maddpg documentation (the SB3 convention: reST + autodoc)."""

import sb3_maddpg

project = "sb3-maddpg"
author = "the sb3-maddpg developers"
release = sb3_maddpg.__version__
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.viewcode"]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
exclude_patterns = ["_build"]
html_theme = "alabaster"
nitpicky = False
