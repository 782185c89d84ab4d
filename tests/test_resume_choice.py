"""``--resume`` and ``resume(folder)`` take the right checkpoint: the run of this algorithm and seed, and
the previous checkpoint when the newest one's replay buffer is corrupt (sb3_maddpg.common.persistence.checkpoints)."""

import os
import pathlib

import pytest
from conftest import SPREAD
from stable_baselines3.common.env_util import make_vec_env

from sb3_maddpg import MADDPG
from sb3_maddpg.common.persistence import ResumableCheckpointCallback, latest_checkpoint, resume
from sb3_maddpg.zoo import cli

TINY = dict(learning_starts=10, batch_size=8, buffer_size=200, policy_kwargs=dict(net_arch=[8]))
DASHED = "sb3_maddpg-SimpleSpread-v0"


def run(folder: pathlib.Path, seed: int, steps: int = 40) -> pathlib.Path:
    model = MADDPG("MlpPolicy", make_vec_env(SPREAD), seed=seed, **TINY)
    model.learn(steps, callback=ResumableCheckpointCallback(20, str(folder), keep_replay_buffers=None))
    return folder


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> pathlib.Path:
    """Two runs of one env: seed 1, then (newer) seed 2."""
    logs = tmp_path_factory.mktemp("logs")
    run(logs / "maddpg" / f"{DASHED}_1", seed=1)
    run(logs / "maddpg" / f"{DASHED}_2", seed=2)
    return logs


def test_resume_takes_the_run_of_the_seed_given_not_the_newest(logs):
    argv = ["--env", SPREAD, "-f", str(logs), "--seed", "1"]
    assert cli.find_resume_checkpoint(argv, None).parent.name == f"{DASHED}_1"
    assert argv.count("--seed") == 1


def test_without_a_seed_resume_takes_the_newest_and_records_its_seed(logs, capsys):
    argv = ["--env", SPREAD, "-f", str(logs)]
    checkpoint = cli.find_resume_checkpoint(argv, None)
    assert checkpoint.parent.name == f"{DASHED}_2" and checkpoint.name == "rl_model_40_steps.zip"
    assert argv[-2:] == ["--seed", "2"]  # so that the resumed run's args.yml says the seed it goes on with
    assert "seed 2" in capsys.readouterr().out


def test_a_seed_no_run_has_is_refused_naming_the_runs_there(logs):
    with pytest.raises(SystemExit, match=r"No resumable checkpoint of algorithm MADDPG and seed 3 .*seed 2"):
        cli.find_resume_checkpoint(["--env", SPREAD, "-f", str(logs), "--seed", "3"], None)


def test_a_checkpoint_of_another_seed_given_by_path_is_refused(logs):
    checkpoint = logs / "maddpg" / f"{DASHED}_2" / "rl_model_40_steps.zip"
    with pytest.raises(SystemExit, match="is of a run with seed 2, not --seed 1"):
        cli.find_resume_checkpoint(["--env", SPREAD, "--seed", "1"], str(checkpoint))


@pytest.mark.parametrize("damage", ["truncate", "garbage"])
def test_a_corrupt_newest_buffer_falls_back_to_the_previous_checkpoint(tmp_path, damage):
    run(tmp_path, seed=0)
    buffer = tmp_path / "rl_model_replay_buffer_40_steps.pkl"
    content = buffer.read_bytes()
    buffer.write_bytes(content[: len(content) // 2] if damage == "truncate" else os.urandom(len(content)))
    with pytest.warns(UserWarning, match=r"rl_model_40_steps.zip .* cannot be read .*trying the previous"):
        assert latest_checkpoint(tmp_path).name == "rl_model_20_steps.zip"
    with pytest.warns(UserWarning, match="trying the previous"):
        model = resume(tmp_path, make_vec_env(SPREAD))
    assert model.num_timesteps == 20 and model.replay_buffer.pos == 20
