# The two set-up commands of the README: `make demo` (the main job; `make demo-quick`) and `make test`.
# Each creates the virtual environment and installs what it needs on first use.
# Prerequisites: Python 3.10+ with its venv module, make, git.
VENV ?= .venv
PYTHON ?= python3
PY := $(VENV)/bin/python
PIP_FLAGS ?= -q
# An index for torch's wheels, e.g. TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu on a
# CPU-only machine, where PyPI's default Linux wheel is a CUDA build of several GB. Unset: pip's
# own configuration decides which build of the version in constraints.txt comes.
TORCH_INDEX_URL ?=
TORCH_INDEX = $(if $(TORCH_INDEX_URL),--extra-index-url $(TORCH_INDEX_URL))
# setuptools announces "Editable installation." for every editable install of a layout like
# this one (envs/ installed as sb3_maddpg.envs): information, not a problem of the package.
QUIET_EDITABLE = PYTHONWARNINGS="ignore:Editable installation"

$(VENV)/.created:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install $(PIP_FLAGS) --upgrade pip
	touch $@

# Both installs are editable (the working tree is what runs), so either may come first.
# The demo trains through the command line (`sb3-maddpg train`), so it needs the zoo extra (rl-zoo3),
# not the test or docs stacks.
$(VENV)/.demo-zoo-installed: $(VENV)/.created setup.cfg pyproject.toml constraints.txt
	$(QUIET_EDITABLE) $(PY) -m pip install $(PIP_FLAGS) $(TORCH_INDEX) -c constraints.txt -e ".[zoo]"
	touch $@

# The tests need every extra.
$(VENV)/.test-installed: $(VENV)/.created setup.cfg pyproject.toml constraints.txt
	$(QUIET_EDITABLE) $(PY) -m pip install $(PIP_FLAGS) $(TORCH_INDEX) -c constraints.txt -e ".[test,docs]"
	touch $@

install: $(VENV)/.test-installed

# MADDPG and IDDPG on speaker-listener with their YAML entries, side by side (ARGS: the script's options).
demo: $(VENV)/.demo-zoo-installed
	$(PY) examples/speaker_listener.py $(ARGS)

# The same with 320,000 steps per algorithm instead of 832,000: under 3 minutes on 2 cores.
demo-quick: $(VENV)/.demo-zoo-installed
	$(PY) examples/speaker_listener.py --quick $(ARGS)

lint: $(VENV)/.test-installed
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

test: lint
	$(PY) -m pytest -n 2 --durations=15 $(PYTEST_ARGS)

docs: $(VENV)/.test-installed
	$(PY) -m sphinx -W --keep-going -b html docs docs/_build/html

.PHONY: install demo demo-quick lint test docs
