"""Models saved before the networks became actor and critic classes still load, every tensor in place.

The files in tests/data were written by sb3-maddpg at commit 4233af8 (so they load through the
allow_pickle opt-in), where the actor's layers were ``actor.0.weight`` (now ``actor.mu.0.weight``), the
critic's ``critic.0.weight`` (now ``critic.qf.0.weight``) and the inferred policies'
``inferred.0.weight`` (now ``inferred.net.0.weight``).
"""

import io
import pathlib
import re
import zipfile

import pytest
import torch as th
from conftest import SPEAKER_LISTENER, SPREAD

from sb3_maddpg import IDDPG, MADDPG

DATA = pathlib.Path(__file__).parent / "data"
NESTED = {"actor": "mu", "actor_target": "mu", "critic": "qf", "critic_target": "qf"}
NESTED |= {"inferred": "net", "inferred_target": "net"}
FILES = [
    (MADDPG, "maddpg_0.1.0_inferred_twin.zip", SPEAKER_LISTENER, dict(continuous_actions=False)),
    (IDDPG, "iddpg_0.1.0_ensemble_branched.zip", SPREAD, {}),
]


def _saved_policy_tensors(path: pathlib.Path) -> dict[str, th.Tensor]:
    with zipfile.ZipFile(path) as archive:
        return th.load(io.BytesIO(archive.read("policy.pth")), weights_only=True)


def _today_key(old_key: str) -> str:
    network, _, rest = old_key.partition(".")
    return f"{network}.{NESTED[network]}.{rest}" if network in NESTED else old_key


@pytest.mark.parametrize(("algo", "name", "env_id", "env_kwargs"), FILES)
def test_models_saved_with_unnested_layers_load_every_tensor(algo, name, env_id, env_kwargs):
    import gymnasium as gym

    saved = _saved_policy_tensors(DATA / name)
    assert any(re.match(r"(actor|critic)\.\d", key) for key in saved)  # the old layout, really
    model = algo.load(DATA / name, env=gym.make(env_id, **env_kwargs), allow_pickle=True)  # files of 0.1.0 pickle
    loaded = model.policy.state_dict()
    assert set(loaded) == {_today_key(key) for key in saved}
    for key, tensor in saved.items():
        assert th.equal(loaded[_today_key(key)], tensor), key
    model.learn(40)  # the optimizers' saved states fit the networks they step


def test_a_model_saved_today_loads_its_own_keys(tmp_path):
    model = MADDPG("MlpPolicy", SPREAD, learning_starts=10, batch_size=8, buffer_size=100, seed=0).learn(20)
    model.save(tmp_path / "model.zip")
    loaded = MADDPG.load(tmp_path / "model.zip")
    for key, tensor in model.policy.state_dict().items():
        assert th.equal(loaded.policy.state_dict()[key], tensor), key
