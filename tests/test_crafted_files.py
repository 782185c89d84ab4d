"""Files from strangers: a model, a replay buffer or VecNormalize statistics crafted to hurt are refused
before they are unpacked or used (sb3_maddpg.common.persistence: limits, replay_buffers, normalization)."""

import base64
import io
import json
import math
import pathlib
import pickle
import zipfile

import gymnasium as gym
import numpy as np
import pytest
from conftest import SPREAD
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_maddpg import MADDPG
from sb3_maddpg.common.persistence import files as load_limits
from sb3_maddpg.common.persistence import model_files as persistence
from sb3_maddpg.common.persistence.files import LIMITS, json_depth, parse_json
from sb3_maddpg.common.persistence.normalization import read_vec_normalize, write_vec_normalize
from sb3_maddpg.common.persistence.plain import resolve_class
from sb3_maddpg.common.persistence.replay_buffers import BUFFER_METADATA

TINY = dict(learning_starts=20, batch_size=8, buffer_size=200, seed=0, policy_kwargs=dict(net_arch=[8]))
FAST = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    folder = tmp_path_factory.mktemp("trained")
    model = MADDPG("MlpPolicy", SPREAD, **TINY).learn(60)
    model.save(folder / "model.zip")
    model.save_replay_buffer(folder / "buffer.pkl")
    return model, folder


@pytest.fixture
def limits():
    saved = LIMITS.__dict__.copy()
    yield LIMITS
    LIMITS.__dict__.update(saved)


def members_of(path: pathlib.Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


def write_zip(path: pathlib.Path, members: dict[str, bytes]) -> pathlib.Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, payload in members.items():
            zf.writestr(name, payload)
    return path


def npy(array: np.ndarray) -> bytes:
    out = io.BytesIO()
    np.lib.format.write_array(out, array, allow_pickle=False)
    return out.getvalue()


# -- model files ---------------------------------------------------------------------------------------
def test_a_data_member_of_whitespace_is_refused_at_its_limit(trained, tmp_path, limits):
    members = members_of(trained[1] / "model.zip")
    limits.max_json_bytes = 2 * len(members["data"])
    bomb = write_zip(tmp_path / "bomb.zip", {**members, "data": members["data"] + b" " * (4 * len(members["data"]))})
    with pytest.raises(ValueError, match=r"bytes of JSON, above the limit of .*LIMITS.max_json_bytes"):
        MADDPG.load(bomb)


def test_json_nested_deeper_than_the_limit_is_refused_not_a_recursion_error(trained, tmp_path):
    members = members_of(trained[1] / "model.zip")
    deep = b'{"x": ' + b"[" * 100_000 + b"]" * 100_000 + b"}"
    with pytest.raises(ValueError, match=r"nests JSON 100001 deep, above the limit of 100"):
        MADDPG.load(write_zip(tmp_path / "deep.zip", {**members, "data": deep}))


@FAST
@given(
    text=st.recursive(
        st.none() | st.integers() | st.text(max_size=5),
        lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner, max_size=3),
        max_leaves=30,
    )
)
def test_json_depth_is_the_parsers_nesting(text):
    raw = json.dumps(text).encode()

    def depth(value) -> int:
        children = value.values() if isinstance(value, dict) else value if isinstance(value, list) else None
        return 0 if children is None else 1 + max(map(depth, children), default=0)

    assert json_depth(raw) == depth(text) and parse_json(raw, "x") == text


@FAST
@given(excess=st.integers(-300, 300))
def test_a_member_above_the_member_limit_is_refused_by_name(trained, limits, excess):
    members = members_of(trained[1] / "model.zip")
    limits.max_member_bytes = max(map(len, members.values()))
    crafted = io.BytesIO()
    write_zip(crafted, {**members, "extra.bin": b"\0" * max(limits.max_member_bytes + excess, 0)})
    crafted.seek(0)
    if excess > 0:
        with pytest.raises(ValueError, match=r"the member 'extra.bin' unpacks to more than .* member limit"):
            persistence.read_archive(crafted)
    else:
        assert persistence.read_archive(crafted)[1]["seed"] == 0


def test_the_total_of_the_members_is_bounded(trained, tmp_path, limits):
    members = members_of(trained[1] / "model.zip")
    limits.max_total_bytes = sum(map(len, members.values())) + 10
    crafted = write_zip(tmp_path / "crafted.zip", {**members, "extra.bin": b"\0" * 100})
    with pytest.raises(ValueError, match="total limit"):
        MADDPG.load(crafted)


class Payload:
    def __init__(self, marker: pathlib.Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return exec, (f"open({str(self.marker)!r}, 'a').write('ran')",)


def test_the_file_is_read_once_so_a_file_swapped_after_the_check_never_reaches_sb3(trained, tmp_path, monkeypatch):
    path, marker = tmp_path / "model.zip", tmp_path / "ran"
    path.write_bytes((trained[1] / "model.zip").read_bytes())
    members = members_of(path)
    data = json.loads(members["data"])
    data["evil"] = {":type:": "<class 'x'>", ":serialized:": base64.b64encode(pickle.dumps(Payload(marker))).decode()}
    swapped = {**members, "data": json.dumps(data).encode()}
    original = persistence.read_file_bytes

    def read_then_swap(file, source):
        content = original(file, source)
        write_zip(path, swapped)  # what SB3's loader would open if it read the path again
        return content

    monkeypatch.setattr(persistence, "read_file_bytes", read_then_swap)
    model = MADDPG.load(path)
    assert not marker.exists() and not hasattr(model, "evil")


@pytest.mark.parametrize(
    "name",
    [
        "sb3_maddpg.common.persistence:zipfile.ZipFile",
        "sb3_maddpg.common.persistence:io.FileIO",
        "sb3_maddpg.common.persistence:pathlib.Path",
        "sb3_maddpg.common.normalization:mock.MagicMock",
        "sb3_maddpg.common.safe_serialization:functools.partial",
        "sb3_maddpg.zoo.cli:yaml.UnsafeLoader",
        "sb3_maddpg.common.safe_serialization:importlib.machinery.SourceFileLoader",
        "sb3_maddpg.common.persistence:ReplayBuffer",  # SB3's, but not under this name
        "sb3_maddpg.zoo.__main__:main",
        "sb3_maddpg.maddpg.policies:MADDPGPolicy.__init__.__globals__",
    ],
)
def test_the_allowlist_follows_no_attribute_chain(name):
    with pytest.raises(ValueError, match="not on the allowlist"):
        resolve_class(name)
    assert resolve_class("sb3_maddpg.maddpg.policies:MADDPGPolicy").__name__ == "MADDPGPolicy"


def test_set_parameters_refuses_a_bomb_with_loads_message(trained, tmp_path, limits):
    """set_parameters read the path with SB3's loader: no size limit, and a second read of the file."""
    members = members_of(trained[1] / "model.zip")
    limits.max_member_bytes = max(map(len, members.values()))
    bomb = write_zip(tmp_path / "bomb.zip", {**members, "policy.pth": b"\0" * (64 * limits.max_member_bytes)})
    message = r"is not a readable sb3-maddpg model .*the member 'policy.pth' unpacks to more than .* member limit"
    for path in (bomb, tmp_path / "bomb"):  # SB3's suffix rule too
        with pytest.raises(ValueError, match=message):
            trained[0].set_parameters(path)
    with pytest.raises(ValueError, match=message):
        MADDPG.load(bomb)
    with bomb.open("rb") as file, pytest.raises(ValueError, match=message.replace("is not", "the model file is not")):
        trained[0].set_parameters(file)


def test_set_parameters_reads_the_file_once_and_loads_the_saved_parameters(trained, tmp_path, monkeypatch):
    model, folder = trained
    fresh = MADDPG("MlpPolicy", SPREAD, **{**TINY, "seed": 1})
    obs = gym.make(SPREAD).reset(seed=0)[0]
    assert not np.allclose(fresh.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    path = tmp_path / "model.zip"
    path.write_bytes((folder / "model.zip").read_bytes())
    original, reads = persistence.read_file_bytes, []

    def read_then_swap(file, source):
        reads.append(source)
        content = original(file, source)
        path.write_bytes(b"not a zip")  # what SB3's loader would open if it read the path again
        return content

    monkeypatch.setattr(persistence, "read_file_bytes", read_then_swap)
    fresh.set_parameters(path)
    assert reads == [str(path)]  # through the bounded read, once
    np.testing.assert_array_equal(fresh.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    other = MADDPG("MlpPolicy", SPREAD, **{**TINY, "seed": 2})
    other.set_parameters(model.get_parameters())  # a dict passes through, as in SB3
    np.testing.assert_array_equal(other.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


# -- replay buffers ----------------------------------------------------------------------------------------
def rewrite_buffer(source: pathlib.Path, target: pathlib.Path, arrays=None, attributes=None, drop=()) -> pathlib.Path:
    members = members_of(source)
    metadata = json.loads(np.load(io.BytesIO(members[f"{BUFFER_METADATA}.npy"])).item())
    metadata["attributes"].update(attributes or {})
    members[f"{BUFFER_METADATA}.npy"] = npy(np.array(json.dumps(metadata)))
    members.update({f"{name}.npy": npy(array) for name, array in (arrays or {}).items()})
    for name in drop:
        del members[f"{name}.npy"]
    return write_zip(target, members)


def stored(path: pathlib.Path, name: str) -> np.ndarray:
    return np.load(io.BytesIO(members_of(path)[f"{name}.npy"]))


@pytest.mark.parametrize(
    ("attributes", "message"),
    [
        ({"pos": 5000}, r"its pos is 5000, where an integer in \[0, buffer_size=200\)"),
        ({"pos": -1}, r"its pos is -1"),
        ({"pos": "600"}, r"its pos is '600'"),
        ({"full": "no"}, r"its full is 'no', where True or False belongs"),
        ({"buffer_size": 10}, r"its pos is 60, where an integer in \[0, buffer_size=10\)"),
        ({"buffer_size": 10.5}, r"its buffer_size is 10.5"),
        ({"n_envs": 0}, r"its n_envs is 0"),
        ({"action_dim": 7}, r"its action_dim is 7, but its spaces and options give 15"),
    ],
)
def test_counters_and_sizes_out_of_range_are_refused(trained, tmp_path, attributes, message):
    crafted = rewrite_buffer(trained[1] / "buffer.pkl", tmp_path / "crafted.pkl", attributes=attributes)
    with pytest.raises(ValueError, match=message):
        trained[0].load_replay_buffer(crafted)


def test_a_missing_array_is_named(trained, tmp_path):
    crafted = rewrite_buffer(trained[1] / "buffer.pkl", tmp_path / "crafted.pkl", drop=["agent_rewards"])
    with pytest.raises(ValueError, match=r"crafted.pkl .*lacks the arrays \['agent_rewards'\]"):
        trained[0].load_replay_buffer(crafted)


ROW_ARRAYS = ["observations", "next_observations", "actions", "rewards", "dones", "timeouts", "agent_rewards"]
DTYPES = [np.float32, np.float64, np.int8, np.uint8, np.complex64, np.bool_, np.dtype("<U3")]


@FAST
@given(
    name=st.sampled_from(ROW_ARRAYS),
    dtype=st.sampled_from(DTYPES),
    row_change=st.integers(-3, 3),
    trailing_change=st.integers(-1, 1),
)
def test_an_array_of_another_shape_or_dtype_is_refused_before_it_is_unpacked(
    trained, tmp_path, name, dtype, row_change, trailing_change
):
    good = stored(trained[1] / "buffer.pkl", name)
    shape = (max(good.shape[0] + row_change, 0), *good.shape[1:-1], max(good.shape[-1] + trailing_change, 1))
    crafted_array = np.zeros(shape, dtype=dtype)
    crafted = rewrite_buffer(trained[1] / "buffer.pkl", tmp_path / "crafted.pkl", arrays={name: crafted_array})
    if shape == good.shape and crafted_array.dtype == good.dtype:
        trained[0].load_replay_buffer(crafted)
        assert trained[0].replay_buffer.pos == 60
    else:
        with pytest.raises(ValueError, match=f"its array {name!r} has shape"):
            trained[0].load_replay_buffer(crafted)


def test_a_small_file_claiming_a_huge_array_is_refused_before_it_is_unpacked(trained, tmp_path):
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f4", "fortran_order": False, "shape": (300_000_000,)})
    members = members_of(rewrite_buffer(trained[1] / "buffer.pkl", tmp_path / "ok.pkl"))
    members["observations.npy"] = b"\x93NUMPY\x01\x00" + header.getvalue()[8:] + b"\0" * 1000
    with pytest.raises(ValueError, match=r"its array 'observations' has shape \(300000000,\)"):
        trained[0].load_replay_buffer(write_zip(tmp_path / "bomb.pkl", members))


def test_arrays_above_the_buffer_limit_are_refused(trained, tmp_path, limits):
    limits.max_buffer_bytes = 1000
    with pytest.raises(ValueError, match="above the limit of 1,000"):
        trained[0].load_replay_buffer(trained[1] / "buffer.pkl")


@pytest.mark.parametrize(("name", "value"), [("rewards", np.nan), ("observations", np.inf), ("dones", 0.5)])
def test_non_finite_values_and_flags_other_than_0_and_1_are_refused(trained, tmp_path, name, value):
    array = stored(trained[1] / "buffer.pkl", name).copy()
    array.reshape(-1)[3] = value
    crafted = rewrite_buffer(trained[1] / "buffer.pkl", tmp_path / "crafted.pkl", arrays={name: array})
    with pytest.raises(ValueError, match=f"its array {name!r} holds"):
        trained[0].load_replay_buffer(crafted)


def test_a_checkpoint_buffer_holds_only_its_filled_rows_and_loads_back_the_same(tmp_path):
    model = MADDPG("MlpPolicy", SPREAD, **{**TINY, "buffer_size": 1_000_000}).learn(60)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    assert (tmp_path / "buffer.pkl").stat().st_size < 100_000  # the full buffer: 1,000,000 rows, about 0.5 GB
    before = {name: value.copy() for name, value in vars(model.replay_buffer).items() if isinstance(value, np.ndarray)}
    model.load_replay_buffer(tmp_path / "buffer.pkl")
    after = vars(model.replay_buffer)
    assert all(
        np.array_equal(after[name], value) and after[name].dtype == value.dtype for name, value in before.items()
    )


# -- VecNormalize statistics ---------------------------------------------------------------------------------
def vec_normalize_file(tmp_path: pathlib.Path, change) -> pathlib.Path:
    env = VecNormalize(DummyVecEnv([lambda: gym.make(SPREAD)]))
    write_vec_normalize(env, tmp_path / "vecnormalize.json")
    content = json.loads((tmp_path / "vecnormalize.json").read_text())
    change(content)
    (tmp_path / "vecnormalize.json").write_text(json.dumps(content))
    return tmp_path / "vecnormalize.json"


def _set_rms(content, key, field, value):
    rms = content["statistics"]["obs_rms_by_key"][""] if key == "obs" else content["statistics"]["ret_rms"]
    items = dict(rms["items"])
    if field == "count":
        items["count"] = value
    else:
        array = np.frombuffer(base64.b64decode(items[field]["data"]), dtype=items[field]["dtype"]).copy()
        array.reshape(-1)[0] = value
        items[field]["data"] = base64.b64encode(array.tobytes()).decode()
    rms["items"] = [[name, item] for name, item in items.items()]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda c: _set_rms(c, "obs", "var", -1.0), r"key 'obs_rms_by_key'\[''\]: 'mean' and 'var' .* be >= 0"),
        (lambda c: _set_rms(c, "obs", "var", math.nan), r"key 'obs_rms_by_key'\[''\]: its 'var' is not finite"),
        (lambda c: _set_rms(c, "obs", "mean", math.inf), r"its 'mean' is not finite"),
        (lambda c: _set_rms(c, "ret", "count", -3), r"key 'ret_rms': .*'count' a number > 0"),
        (lambda c: c["settings"].update(clip_obs=math.nan), r"its setting 'clip_obs' is nan"),
        (lambda c: c["settings"].update(clip_obs=-1.0), r"its setting 'clip_obs' is -1.0"),
        (lambda c: c["settings"].update(norm_obs="yes"), r"its setting 'norm_obs' is 'yes'"),
        (lambda c: c["settings"].pop("gamma"), r"its settings lack the keys \['gamma'\]"),
        (lambda c: c["statistics"].pop("ret_rms"), r"its key 'ret_rms' is missing"),
        (lambda c: c["statistics"].pop("obs_rms_by_key"), r"no observation statistics for \[''\]"),
        (lambda c: c.pop("statistics"), r"its key 'statistics' is missing"),
    ],
)
def test_vec_normalize_statistics_are_checked_naming_the_file_and_key(tmp_path, change, message):
    path = vec_normalize_file(tmp_path, change)
    with pytest.raises(ValueError, match=f"vecnormalize.json.*{message}"):
        read_vec_normalize(path, DummyVecEnv([lambda: gym.make(SPREAD)]))


def test_limits_are_documented_fields():
    assert set(vars(load_limits.LoadLimits())) == {
        "max_file_bytes",
        "max_member_bytes",
        "max_total_bytes",
        "max_json_bytes",
        "max_json_depth",
        "max_buffer_bytes",
    }


@pytest.mark.parametrize(
    ("arrays", "attributes", "message"),
    [
        ({"add": np.zeros(3)}, None, r"it holds \['add'\], which a MultiAgentReplayBuffer does not have"),
        ({"observation_space": np.zeros(3)}, None, r"it holds \['observation_space'\]"),
        (None, {"sample": 5}, r"it holds \['sample'\]"),
    ],
)
def test_members_and_attributes_the_class_does_not_keep_are_refused(trained, tmp_path, arrays, attributes, message):
    """An array or attribute named like a method would shadow it (``buffer.sample`` an int)."""
    crafted = rewrite_buffer(trained[1] / "buffer.pkl", tmp_path / "crafted.pkl", arrays=arrays, attributes=attributes)
    with pytest.raises(ValueError, match=message):
        trained[0].load_replay_buffer(crafted)
