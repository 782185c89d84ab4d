"""Every way into a model is checked as the constructor checks it (sb3_maddpg.common.validation):
``load(**kwargs)``, the values inside a loaded file, ``allow_pickle``, and the command line."""

import json
import math
import pathlib
import zipfile

import gymnasium as gym
import numpy as np
import pytest
from conftest import SPREAD

from sb3_maddpg import IDDPG, MADDPG, MATD3
from sb3_maddpg.common.persistence.plain import ALLOW_PICKLE_ENV_VAR, pickle_allowed
from sb3_maddpg.zoo import cli

TINY = dict(learning_starts=20, batch_size=8, buffer_size=100, seed=0, policy_kwargs=dict(net_arch=[8]))
#: (keyword, bad value, what the message names): each one the constructor refuses.
BAD_SETTINGS = [
    ("batch_size", 0, r"batch_size=0 is not valid"),
    ("max_grad_norm", -1.0, r"max_grad_norm=-1.0 is not valid"),
    ("gamma", -2.0, r"gamma=-2.0 is not valid"),
    ("learning_rate", True, r"learning_rate=True \(bool\) is not valid"),
    ("sub_policy_per_team", "no", r"sub_policy_per_team='no' is not valid: True or False"),
    ("infer_policies", "yes", r"infer_policies='yes' is not valid: True or False"),
    ("n_sub_policies", math.inf, r"n_sub_policies=inf is not valid"),
    ("policy_delay", 1.5, r"policy_delay=1.5 is not valid"),
    ("batch_size", 1000, r"batch_size=1000 is not valid: a batch holds at most buffer_size=100"),
]


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> pathlib.Path:
    path = tmp_path_factory.mktemp("saved") / "model.zip"
    MADDPG("MlpPolicy", SPREAD, **TINY).save(path)
    return path


def with_data(source: pathlib.Path, target: pathlib.Path, **entries) -> pathlib.Path:
    """A copy of ``source`` whose ``data`` JSON holds ``entries``."""
    with zipfile.ZipFile(source) as zf:
        members = {info: zf.read(info.filename) for info in zf.infolist()}
    with zipfile.ZipFile(target, "w") as zf:
        for info, payload in members.items():
            if info.filename == "data":
                payload = json.dumps({**json.loads(payload), **entries}).encode()
            zf.writestr(info, payload)
    return target


@pytest.mark.parametrize(("name", "value", "message"), BAD_SETTINGS)
def test_the_constructor_and_load_refuse_the_same_values_with_the_same_message(saved, name, value, message):
    with pytest.raises(ValueError, match=message):
        MADDPG("MlpPolicy", SPREAD, **{**TINY, name: value})
    with pytest.raises(ValueError, match=message):
        MADDPG.load(saved, **{name: value})


GOOD = dict(TINY, max_grad_norm=0.5, gamma=0.9, learning_rate=1e-3, sub_policy_per_team=False, infer_policies=False)


@pytest.mark.parametrize(("name", "value", "message"), BAD_SETTINGS)
def test_values_inside_a_file_are_refused_naming_the_file_unless_load_replaces_them(
    saved, tmp_path, name, value, message
):
    crafted = with_data(saved, tmp_path / "crafted.zip", **{name: value})
    with pytest.raises(ValueError, match=f"crafted.zip holds a setting that the constructor refuses: {message}"):
        MADDPG.load(crafted)
    assert getattr(MADDPG.load(crafted, **{name: GOOD.get(name, 1)}), name) == GOOD.get(name, 1)


@pytest.mark.parametrize("algorithm", [IDDPG, MATD3])
def test_every_algorithm_checks_what_load_is_given(tmp_path, algorithm):
    algorithm("MlpPolicy", SPREAD, **TINY).save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match="max_grad_norm=-1.0 is not valid"):
        algorithm.load(tmp_path / "model.zip", max_grad_norm=-1.0)
    assert algorithm.load(tmp_path / "model.zip", gamma=0.9).gamma == 0.9


def test_a_smaller_buffer_to_play_with_loads_as_rl_zoo3s_enjoy_asks(saved):
    assert MADDPG.load(saved, buffer_size=1, custom_objects={"learning_rate": 0.0}).batch_size == 8


@pytest.mark.parametrize("value", ["false", "true", 0, 1, 1.0, [], "0"])
def test_allow_pickle_is_a_boolean_or_none(saved, value, monkeypatch):
    monkeypatch.delenv(ALLOW_PICKLE_ENV_VAR, raising=False)
    with pytest.raises(ValueError, match=r"allow_pickle=.* is not valid: True, False or None"):
        MADDPG.load(saved, allow_pickle=value)
    with pytest.raises(ValueError, match="allow_pickle"):
        pickle_allowed(value)
    assert pickle_allowed(None) is False and pickle_allowed(True) is True


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train", "-params", "junk"], r"-params 'junk': it is not key:value"),
        (["train", "-params", "gamma:0.9", "batch_size:(("], r"'batch_size:\(\(': its value is not a Python"),
        (["train", "-n", "-5"], r"-n '-5': the number of env steps is a whole number > 0"),
        (["enjoy", "-n", "0"], r"-n '0'"),
    ],
)
def test_the_command_line_refuses_malformed_options_before_rl_zoo3_runs(argv, message):
    with pytest.raises(SystemExit, match=message):
        cli.main([argv[0], "--env", "sb3_maddpg/SimpleSpread-v0", *argv[1:]])


def test_record_video_refuses_an_output_folder_it_cannot_write(tmp_path, monkeypatch):
    (tmp_path / "a_file").write_text("")
    with pytest.raises(SystemExit, match="a_file is not a folder this user can write to"):
        cli.main(["record_video", "--env", "sb3_maddpg/SimpleSpread-v0", "-o", str(tmp_path / "a_file" / "videos")])
    # A read-only folder (root writes anywhere, so the permission is what os.access says).
    monkeypatch.setattr("sb3_maddpg.zoo.cli_checks.os.access", lambda path, mode: pathlib.Path(path) != tmp_path)
    with pytest.raises(SystemExit, match="is not a folder this user can write to"):
        cli.main(["record_video", "--env", "sb3_maddpg/SimpleSpread-v0", "-o", str(tmp_path / "videos")])


def test_params_from_the_command_line_reach_loads_checks(saved, tmp_path):
    """``train -i model.zip -params batch_size:0`` went to ``load`` unchecked and trained on NaN losses."""
    argv = ["train", "--env", "sb3_maddpg/SimpleSpread-v0", "-f", str(tmp_path), "-n", "10", "-i", str(saved)]
    with pytest.raises(ValueError, match="batch_size=0 is not valid"):
        cli.main([*argv, "-params", "batch_size:0", "learning_starts:0"])


def test_options_and_spaces_the_buffer_cannot_serve_are_refused_at_construction():
    with pytest.raises(ValueError, match=r"replay_buffer_kwargs\['n_agents'\]=2 is not valid: the env has 3 agents"):
        MADDPG("MlpPolicy", SPREAD, **{**TINY, "replay_buffer_kwargs": dict(n_agents=2)})
    env = gym.make(SPREAD)
    space = gym.spaces.Box(0, 255, env.observation_space.shape, np.uint8)
    as_bytes = gym.wrappers.TransformObservation(env, lambda obs: obs.astype(np.uint8), space)
    with pytest.raises(ValueError, match="observation_space=.* is not valid: the joint observations are floats"):
        MADDPG("MlpPolicy", as_bytes, **TINY)


class JointBoxEnv(gym.Env):
    """Joint spaces given directly (no JointEnv): 3 agents of 4 observations, the action space as given."""

    observation_space = gym.spaces.Box(-1, 1, (3, 4), np.float32)

    def __init__(self, action_space: gym.spaces.Space) -> None:
        self.action_space = action_space

    def reset(self, seed=None, options=None):
        return np.zeros((3, 4), np.float32), {}

    def step(self, action):
        return np.zeros((3, 4), np.float32), 0.0, False, False, {}


@pytest.mark.parametrize("algorithm", [MADDPG, IDDPG, MATD3])
def test_integer_box_actions_and_action_size_0_are_refused_at_construction(algorithm):
    """They used to crash at the first update, after learning_starts (check_buffer_spaces)."""
    integers = JointBoxEnv(gym.spaces.Box(-1, 1, (3, 2), np.int64))
    with pytest.raises(ValueError, match="action_space=.* is not valid: continuous actions are floats; use Multi"):
        algorithm("MlpPolicy", integers, **TINY)
    empty = JointBoxEnv(gym.spaces.Box(-1, 1, (3, 0), np.float32))
    with pytest.raises(ValueError, match="action_space=.* is not valid: every agent needs at least one action value"):
        algorithm("MlpPolicy", empty, **TINY)
    algorithm("MlpPolicy", JointBoxEnv(gym.spaces.Box(-1, 1, (3, 2), np.float32)), **TINY)  # floats: built
