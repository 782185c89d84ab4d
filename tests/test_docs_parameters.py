"""The algorithms' and policies' pages: every parameter described, no private parameter shown.

The parameter lists are written by the docs' local Sphinx extension (``docs/_ext/parameters.py``)
from the classes' docstrings; these tests check what it produces for each class.
"""

from __future__ import annotations

import inspect
import pathlib
import sys

import pytest

from sb3_maddpg import IDDPG, MADDPG, MATD3
from sb3_maddpg.iddpg.policies import IDDPGPolicy
from sb3_maddpg.maddpg.policies import MADDPGPolicy

pytest.importorskip("sphinx", reason="Sphinx is missing: pip install -e '.[docs]'")
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "docs" / "_ext"))
import parameters  # docs/_ext is not a package: found through the path above

DOCUMENTED = [MADDPG, IDDPG, MATD3, MADDPGPolicy, IDDPGPolicy]


def rendered(cls: type) -> tuple[str, list[str]]:
    """The signature and docstring lines Sphinx shows for ``cls``."""
    signature, _ = parameters.complete_signature(None, "class", cls.__name__, cls, {}, "(...)", None)
    lines = (inspect.getdoc(cls) or "").splitlines()
    parameters.complete_docstring(None, "class", cls.__name__, cls, {}, lines)
    return signature, lines


@pytest.mark.parametrize("cls", DOCUMENTED, ids=lambda cls: cls.__name__)
def test_every_parameter_has_a_description_and_none_is_private(cls):
    signature, lines = rendered(cls)
    shown = [p.name for p in parameters.public_parameters(cls)]
    described = [name for name in shown if any(line.startswith(f":param {name}:") for line in lines)]
    assert shown and described == shown, f"{cls.__name__}: no description for {sorted(set(shown) - set(described))}"
    assert "_init_setup_model" not in signature and "*args" not in signature and "**" not in signature, signature
    assert not any(line.startswith(":param _") for line in lines)


def test_a_subclass_shows_the_base_parameters_with_its_own_defaults():
    signature, lines = rendered(MATD3)
    assert signature.startswith("(policy, env, learning_rate=0.001,"), signature
    assert signature.endswith("target_policy_noise=0.2, target_noise_clip=0.5, policy_delay=2)"), signature
    # MATD3's own description of what it changes wins over MADDPG's.
    assert any(line.startswith(":param policy_delay:") and "MADDPG: 1" in line for line in lines)
    assert "n_critics`` defaults to 2" in " ".join(parameters.described_parameters(MATD3)["policy_kwargs"])


def test_class_defaults_are_written_as_source():
    assert "activation_fn=nn.ReLU," in rendered(MADDPGPolicy)[0]
