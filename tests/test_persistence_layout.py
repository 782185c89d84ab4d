"""The save/load/resume front (sb3_maddpg.common.persistence): one declaration per saved attribute,
no upward imports from common/, and the public names at the package's top level."""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys
import textwrap

import pytest
from conftest import SPREAD
from stable_baselines3.common.env_util import make_vec_env

import sb3_maddpg
from sb3_maddpg import MADDPG
from sb3_maddpg.common import persistence
from sb3_maddpg.common.persistence import SavedAttributes
from sb3_maddpg.common.persistence.model_files import algorithm_named, read_archive

TINY = dict(learning_starts=20, batch_size=8, buffer_size=100, seed=0, policy_kwargs=dict(net_arch=[8]))
COMMON = pathlib.Path(sb3_maddpg.__file__).parent / "common"


class StepCounter:
    """A plain value object (numbers only), rebuilt from its attributes when a file is loaded."""

    def __init__(self, start: int) -> None:
        self.count = start


class CountingMADDPG(MADDPG):
    """MADDPG with one saved attribute of a new value class and one attribute that is not saved."""

    saved_attributes = SavedAttributes(excluded=("_scratch",), value_classes=(StepCounter,))

    def _setup_model(self) -> None:
        super()._setup_model()
        self._scratch = object()  # not saved: rebuilt here
        if "step_counter" not in vars(self):
            self.step_counter = StepCounter(7)


def test_one_declaration_excludes_an_attribute_and_allows_a_value_class(tmp_path):
    model = CountingMADDPG("MlpPolicy", SPREAD, **TINY)
    excluded = model._excluded_save_params()
    assert "_scratch" in excluded and "temperature_schedule" in excluded and "_rollout_sub_policies" in excluded
    model.step_counter.count = 11
    model.save(tmp_path / "model.zip")
    _, data, manifest = read_archive(tmp_path / "model.zip")
    assert "_scratch" not in data and "step_counter" in manifest["plain"]  # a plain form: no pickle needed
    loaded = CountingMADDPG.load(tmp_path / "model.zip", allow_pickle=False)
    assert type(loaded.step_counter) is StepCounter and loaded.step_counter.count == 11
    assert algorithm_named("CountingMADDPG") is CountingMADDPG  # resume() finds it by the name the file records


def test_the_front_is_four_functions_and_the_algorithms_use_it(tmp_path, monkeypatch):
    assert {"save", "load", "save_checkpoint", "resume"} <= set(persistence.__all__)
    calls = []
    for name in ("save", "load"):
        original = getattr(persistence, name)
        monkeypatch.setattr(persistence, name, lambda *a, _f=original, _n=name, **k: calls.append(_n) or _f(*a, **k))
    model = MADDPG("MlpPolicy", SPREAD, **TINY)
    model.save(tmp_path / "model.zip")
    MADDPG.load(tmp_path / "model.zip")
    assert calls == ["save", "load"]


def _imported_modules(path: pathlib.Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


@pytest.mark.parametrize("module", sorted((COMMON / "persistence").rglob("*.py")), ids=lambda p: p.name)
def test_persistence_imports_neither_the_zoo_nor_rl_zoo3(module):
    upward = {name for name in _imported_modules(module) if name.startswith(("sb3_maddpg.zoo", "rl_zoo3"))}
    assert not upward, f"{module.name} imports {sorted(upward)}"


def test_resume_finds_the_algorithm_without_the_zoo(tmp_path):
    """resume(path, env) with no algorithm= takes the class the checkpoint records, imported on first use
    (MATD3 here, which the resuming process never imports itself); the zoo stays unimported."""
    model = sb3_maddpg.MATD3("MlpPolicy", make_vec_env(SPREAD, 1), **TINY)
    persistence.learn_to(model, 30, callback=persistence.ResumableCheckpointCallback(15, str(tmp_path)))
    script = textwrap.dedent(
        f"""
        import sys
        from stable_baselines3.common.env_util import make_vec_env
        from sb3_maddpg.common.persistence import resume

        resumed = resume({str(tmp_path)!r}, make_vec_env({SPREAD!r}, 1))
        assert type(resumed).__name__ == "MATD3" and resumed.num_timesteps == 30, resumed
        assert not [name for name in sys.modules if name.startswith(("sb3_maddpg.zoo", "rl_zoo3"))]
        """
    )
    subprocess.run([sys.executable, "-c", script], check=True, timeout=300)


@pytest.mark.parametrize(
    "name, module",
    [
        ("LatentEncoder", "sb3_maddpg.autoencoder.networks"),
        ("ObservationAutoencoder", "sb3_maddpg.autoencoder.networks"),
        ("collect_observations", "sb3_maddpg.autoencoder.training"),
        ("train_autoencoder", "sb3_maddpg.autoencoder.training"),
        ("SharedPolicyAdapter", "sb3_maddpg.baselines.ppo"),
        ("make_supersuit_vec_env", "sb3_maddpg.baselines.ppo"),
        ("ResumableCheckpointCallback", "sb3_maddpg.common.persistence.checkpoints"),
        ("resume", "sb3_maddpg.common.persistence.checkpoints"),
        ("learn_to", "sb3_maddpg.common.persistence.checkpoints"),
        ("register_safe_class", "sb3_maddpg.common.persistence.plain"),
    ],
)
def test_public_names_import_from_the_top_level(name, module):
    assert getattr(sb3_maddpg, name).__module__ == module and name in sb3_maddpg.__all__


def test_a_file_naming_a_module_that_is_gone_is_refused_as_not_allowed():
    """A class name of a module this version lacks (an older layout) is refused, not an ImportError."""
    from sb3_maddpg.common.persistence.plain import resolve_class

    with pytest.raises(ValueError, match="not on the allowlist"):
        resolve_class("sb3_maddpg.common.no_such_module:Anything")


@pytest.mark.parametrize(
    "name",
    [
        "sb3_maddpg.common.persistence.model_files:zipfile.ZipFile",
        "sb3_maddpg.common.persistence.files:os.system",
        "sb3_maddpg.common.persistence.normalization:mock.MagicMock",
        "sb3_maddpg.common.persistence.plain:functools.partial",
        "sb3_maddpg.common.persistence.plain:importlib.machinery.SourceFileLoader",
        "sb3_maddpg.common.persistence:checkpoints.ResumableCheckpointCallback",
    ],
)
def test_the_allowlist_follows_no_attribute_chain_through_the_new_modules(name):
    """test_crafted_files' chains, through the modules as they are now laid out."""
    from sb3_maddpg.common.persistence.plain import resolve_class

    with pytest.raises(ValueError, match="not on the allowlist"):
        resolve_class(name)
