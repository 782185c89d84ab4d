"""Loading runs no code from a file unless the user opts in (sb3_maddpg.common.persistence.plain)."""

import base64
import collections
import functools
import io
import json
import pathlib
import pickle
import zipfile

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import SPREAD
from gymnasium import spaces
from rl_zoo3.utils import linear_schedule
from stable_baselines3.common.noise import OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.save_util import load_from_zip_file
from torch import nn

from sb3_maddpg import IDDPG, MADDPG
from sb3_maddpg.common.persistence import plain as safe_serialization
from sb3_maddpg.common.persistence.plain import ALLOW_PICKLE_ENV_VAR, PickleRequiredError, from_plain, to_plain
from sb3_maddpg.common.schedules import ExponentialSchedule, make_schedule

DATA = pathlib.Path(__file__).parent / "data"
EXPECTED = json.loads((DATA / "legacy_expected.json").read_text())
TINY = dict(learning_starts=20, batch_size=8, buffer_size=100, seed=0, policy_kwargs=dict(net_arch=[8]))


class Payload:
    """Unpickling this appends a line to ``marker``: what a crafted file could do instead."""

    def __init__(self, marker: pathlib.Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return exec, (f"open({str(self.marker)!r}, 'a').write('ran\\n')",)


def pickled_entry(marker: pathlib.Path) -> dict:
    return {":type:": "<class 'dict'>", ":serialized:": base64.b64encode(pickle.dumps(Payload(marker))).decode()}


def rewrite_data(path: pathlib.Path, change) -> None:
    """Edit a saved zip's ``data`` JSON in place (the other members are kept as they are)."""
    with zipfile.ZipFile(path) as zf:
        members = {info: zf.read(info.filename) for info in zf.infolist()}
    with zipfile.ZipFile(path, "w") as zf:
        for info, payload in members.items():
            if info.filename == "data":
                data = json.loads(payload)
                change(data)
                payload = json.dumps(data).encode()
            zf.writestr(info, payload)


@pytest.fixture
def saved(tmp_path):
    model = MADDPG("MlpPolicy", SPREAD, **TINY).learn(30)
    model.save(tmp_path / "m.zip")
    return model, tmp_path / "m.zip"


def runs(marker: pathlib.Path) -> int:
    return len(marker.read_text().splitlines()) if marker.exists() else 0


# -- crafted payloads ----------------------------------------------------------------------------------
def test_a_payload_with_no_plain_form_is_refused_without_the_opt_in(saved, tmp_path):
    _, path = saved
    marker = tmp_path / "marker"
    rewrite_data(path, lambda data: data.__setitem__("evil", pickled_entry(marker)))
    with pytest.raises(PickleRequiredError, match=r"'evil'.*allow_pickle=True.*SB3_MADDPG_ALLOW_PICKLE=1"):
        MADDPG.load(path)
    with pytest.raises(PickleRequiredError):
        MADDPG.load(path, env=gym.make(SPREAD))
    assert runs(marker) == 0
    # Opted in, the entry is unpickled exactly once (SB3's own loader does not read it again).
    MADDPG.load(path, allow_pickle=True)
    assert runs(marker) == 1


def test_the_environment_variable_opts_in(saved, tmp_path, monkeypatch):
    _, path = saved
    marker = tmp_path / "marker"
    rewrite_data(path, lambda data: data.__setitem__("evil", pickled_entry(marker)))
    monkeypatch.setenv(ALLOW_PICKLE_ENV_VAR, "1")
    MADDPG.load(path)
    assert runs(marker) == 1
    with pytest.raises(PickleRequiredError):  # an explicit False wins over the variable
        MADDPG.load(path, allow_pickle=False)
    assert runs(marker) == 1


def test_a_payload_in_place_of_a_plain_entry_never_runs(saved, tmp_path):
    """The plain form is used even when pickles are allowed: a swapped pickle is never read."""
    model, path = saved
    marker = tmp_path / "marker"

    def swap(data):
        for key in ("policy_kwargs", "observation_space", "lr_schedule", "action_noise"):
            data[key] = pickled_entry(marker)

    rewrite_data(path, swap)
    for allow in (False, True):
        loaded = MADDPG.load(path, allow_pickle=allow)
        assert loaded.observation_space == model.observation_space
    assert runs(marker) == 0


def test_custom_objects_replace_an_entry_without_the_opt_in(saved, tmp_path):
    _, path = saved
    marker = tmp_path / "marker"
    rewrite_data(path, lambda data: data.__setitem__("evil", pickled_entry(marker)))
    assert MADDPG.load(path, custom_objects={"evil": 3}).evil == 3
    assert runs(marker) == 0


def test_a_crafted_file_cannot_give_a_class_another_role(saved):
    _, path = saved
    with zipfile.ZipFile(path) as zf:
        members = {info: zf.read(info.filename) for info in zf.infolist()}
    with zipfile.ZipFile(path, "w") as zf:
        for info, payload in members.items():
            if info.filename == safe_serialization.MANIFEST_MEMBER:
                manifest = json.loads(payload)
                manifest["plain"]["replay_buffer_class"] = to_plain(nn.ReLU)
                payload = json.dumps(manifest).encode()
            zf.writestr(info, payload)
    with pytest.raises(ValueError, match="not a ReplayBuffer class"):
        MADDPG.load(path)


def test_a_crafted_plain_form_cannot_name_an_arbitrary_class():
    for name in ("os:system", "builtins:eval", "subprocess:Popen", "sb3_maddpg.zoo.__main__:main"):
        with pytest.raises(ValueError, match="not on the allowlist"):
            from_plain({"__plain__": "class", "class": name})
    with pytest.raises(ValueError, match="not a plain value class"):  # allowlisted, but no state restore
        from_plain({"__plain__": "object", "class": "torch.nn.modules.activation:ReLU", "state": None})
    with pytest.raises(ValueError, match="where a tuple class belongs"):
        from_plain({"__plain__": "namedtuple", "class": "torch.optim.adam:Adam", "items": []})


# -- what has a plain form -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "space",
    [
        spaces.Box(-1, 1, (3, 5), np.float32),
        spaces.Box(np.array([0, -np.inf]), np.array([1, np.inf]), dtype=np.float64),
        spaces.Discrete(4, start=1),
        spaces.MultiDiscrete([3, 4, 5]),
        spaces.MultiBinary(3),
        spaces.Dict({"a": spaces.Discrete(2), "b": spaces.Box(0, 1, (2,))}),
        spaces.Tuple([spaces.Discrete(2), spaces.MultiDiscrete([2, 2])]),
    ],
)
def test_spaces_round_trip(space):
    rebuilt = from_plain(json.loads(json.dumps(to_plain(space))))
    assert rebuilt == space and type(rebuilt) is type(space)
    if isinstance(space, spaces.Box):
        assert rebuilt.dtype == space.dtype and np.array_equal(rebuilt.low, space.low)


@pytest.mark.parametrize(
    "schedule",
    [make_schedule(0.3), make_schedule("lin_1e-3"), make_schedule("lin_1.0_0.5_0.8"), make_schedule("exp_1.0_0.1")],
    ids=["constant", "zoo_lin", "linear", "exponential"],
)
def test_schedules_round_trip(schedule):
    rebuilt = from_plain(json.loads(json.dumps(to_plain(schedule))))
    for progress in (1.0, 0.7, 0.2, 0.0):
        assert rebuilt(progress) == schedule(progress)


def test_plain_values_round_trip():
    values = {
        "zoo_schedule": linear_schedule(0.01),
        "exponential": ExponentialSchedule(1.0, 0.5),
        "noise": OrnsteinUhlenbeckActionNoise(np.zeros(3), 0.2 * np.ones(3)),
        "nested": {"net_arch": dict(pi=[8], qf=[16]), "activation_fn": nn.Tanh, "optimizer_class": th.optim.Adam},
        "factory": functools.partial(nn.LeakyReLU, 0.2),
        "deque": collections.deque([{"r": 1.5, "l": 25}], maxlen=10),
        "arrays": (np.arange(6, dtype=np.int16).reshape(2, 3), np.float32(0.25), th.ones(2)),
    }
    rebuilt = from_plain(json.loads(json.dumps(to_plain(values))))
    assert rebuilt["zoo_schedule"](0.5) == 0.005 and rebuilt["exponential"](0.0) == 0.5
    assert np.array_equal(rebuilt["noise"].noise_prev, values["noise"].noise_prev)
    assert rebuilt["nested"] == values["nested"] and rebuilt["deque"] == values["deque"]
    assert rebuilt["factory"]().negative_slope == 0.2
    assert rebuilt["deque"].maxlen == 10
    array, scalar, tensor = rebuilt["arrays"]
    assert array.dtype == np.int16 and np.array_equal(array, values["arrays"][0])
    assert scalar.dtype == np.float32 and th.equal(tensor, th.ones(2))


def test_no_plain_form_for_code():
    for value in (lambda p: p, print, type("Local", (), {}), object()):
        with pytest.raises(safe_serialization.NoPlainForm):
            to_plain(value)


def test_a_custom_callable_needs_the_opt_in(tmp_path):
    model = MADDPG("MlpPolicy", SPREAD, **{**TINY, "learning_rate": lambda progress: 1e-3 * progress})
    model.save(tmp_path / "m")
    with pytest.raises(PickleRequiredError, match="'learning_rate'.*'lr_schedule'"):
        MADDPG.load(tmp_path / "m")
    assert MADDPG.load(tmp_path / "m", allow_pickle=True).lr_schedule(0.5) == pytest.approx(5e-4)


def test_a_saved_model_loads_without_any_unpickling(saved, monkeypatch):
    model, path = saved

    def refuse(*args, **kwargs):
        raise AssertionError("something was unpickled")

    monkeypatch.setattr(pickle, "loads", refuse)
    monkeypatch.setattr(cloudpickle, "loads", refuse)
    loaded = MADDPG.load(path, env=gym.make(SPREAD), force_reset=False)
    assert loaded.num_timesteps == model.num_timesteps and loaded._n_updates == model._n_updates
    assert loaded.lr_schedule(0.5) == model.lr_schedule(0.5) and loaded.train_freq == model.train_freq
    assert loaded.agent_spec == model.agent_spec and np.array_equal(loaded._last_obs, model._last_obs)
    assert loaded.ep_info_buffer == model.ep_info_buffer


def test_sb3s_own_loader_still_reads_the_file(saved):
    model, path = saved
    data, params, _ = load_from_zip_file(path)
    assert data["policy_class"] is type(model.policy) and data["observation_space"] == model.observation_space
    assert "policy" in params


# -- the algorithm a file holds ----------------------------------------------------------------------------
def test_a_file_of_the_other_algorithm_is_refused(tmp_path):
    MADDPG("MlpPolicy", SPREAD, **TINY).save(tmp_path / "maddpg")
    IDDPG("MlpPolicy", SPREAD, **TINY).save(tmp_path / "iddpg")
    with pytest.raises(ValueError, match="holds a MADDPG model.*IDDPG.load"):
        IDDPG.load(tmp_path / "maddpg")
    with pytest.raises(ValueError, match="holds a IDDPG model"):
        MADDPG.load(tmp_path / "iddpg")
    with pytest.raises(ValueError, match="policy class is MADDPGPolicy"):  # legacy files have no name
        IDDPG.load(DATA / "legacy_maddpg.zip", allow_pickle=True)
    with pytest.raises(ValueError, match="policy class is IDDPGPolicy"):
        MADDPG.load(DATA / "legacy_iddpg.zip", allow_pickle=True)


# -- files saved before plain forms --------------------------------------------------------------------------
@pytest.mark.parametrize("algo", [MADDPG, IDDPG])
def test_legacy_models_load_through_the_opt_in_only(algo, tmp_path):
    name = f"legacy_{algo.__name__.lower()}"
    with pytest.raises(PickleRequiredError, match="allow_pickle=True"):
        algo.load(DATA / f"{name}.zip")
    loaded = algo.load(DATA / f"{name}.zip", allow_pickle=True, env=gym.make(SPREAD))
    expected = EXPECTED[name]
    assert (loaded.num_timesteps, loaded._n_updates) == (expected["num_timesteps"], expected["n_updates"])
    obs = np.array(EXPECTED["observation"], dtype=np.float32)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], np.array(expected["action"], np.float32))
    loaded.save(tmp_path / "again")  # saved again, it needs no opt-in
    assert algo.load(tmp_path / "again").num_timesteps == expected["num_timesteps"]


# -- replay buffers ----------------------------------------------------------------------------------------
def test_a_replay_buffer_round_trips_without_pickle(saved, tmp_path):
    model, _ = saved
    model.save_replay_buffer(tmp_path / "buffer")
    with zipfile.ZipFile(tmp_path / "buffer.pkl") as zf:  # an .npz archive under SB3's file name
        assert all(name.endswith(".npy") for name in zf.namelist())
    loaded = MADDPG.load(tmp_path / "m.zip", env=gym.make(SPREAD))
    loaded.load_replay_buffer(tmp_path / "buffer")
    before, after = model.replay_buffer, loaded.replay_buffer
    assert type(after) is type(before) and (after.pos, after.full) == (before.pos, before.full)
    for name, value in vars(before).items():
        if isinstance(value, np.ndarray):
            assert np.array_equal(value, getattr(after, name)), name
    loaded.learn(10, reset_num_timesteps=False)


def test_a_pickled_replay_buffer_is_refused_without_the_opt_in(saved, tmp_path):
    model, _ = saved
    marker = tmp_path / "marker"
    (tmp_path / "evil.pkl").write_bytes(pickle.dumps(Payload(marker)))
    with pytest.raises(PickleRequiredError, match="pickled replay buffer.*allow_pickle=True"):
        model.load_replay_buffer(tmp_path / "evil.pkl")
    assert runs(marker) == 0
    with pytest.raises(ValueError, match="not a replay buffer"):
        model.load_replay_buffer(tmp_path / "evil.pkl", allow_pickle=True)
    assert runs(marker) == 1


def test_a_legacy_replay_buffer_loads_through_the_opt_in(tmp_path):
    model = MADDPG.load(DATA / "legacy_maddpg.zip", allow_pickle=True, env=gym.make(SPREAD))
    with pytest.raises(PickleRequiredError):
        model.load_replay_buffer(DATA / "legacy_replay_buffer.pkl")
    model.load_replay_buffer(DATA / "legacy_replay_buffer.pkl", allow_pickle=True)
    assert model.replay_buffer.size() == EXPECTED["legacy_replay_buffer"]["size"]
    model.learn(10, reset_num_timesteps=False)


def test_a_replay_buffer_that_does_not_fit_is_refused(saved, tmp_path):
    model, _ = saved
    model.save_replay_buffer(tmp_path / "buffer")
    four = MADDPG("MlpPolicy", gym.make(SPREAD, N=4), **TINY)
    with pytest.raises(ValueError, match="does not fit this model: it holds 3 agents, the model has 4"):
        four.load_replay_buffer(tmp_path / "buffer")
    other_step = MADDPG.load(tmp_path / "m.zip", env=gym.make(SPREAD)).learn(5, reset_num_timesteps=False)
    with pytest.raises(ValueError, match="saved at step 30, but this model is at step 35"):
        other_step.load_replay_buffer(tmp_path / "buffer")
    other_step.load_replay_buffer(tmp_path / "buffer", check_timesteps=False)


def test_file_objects_save_and_load(saved, tmp_path):
    model, path = saved
    with open(path, "rb") as file:
        loaded = MADDPG.load(file)
    assert loaded.num_timesteps == model.num_timesteps
    memory = io.BytesIO()
    model.save(memory)
    memory.seek(0)
    assert MADDPG.load(memory).agent_spec == model.agent_spec
