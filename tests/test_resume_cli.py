"""``sb3-maddpg train --resume``, ``-i`` and ``--allow-pickle`` (sb3_maddpg.zoo.experiment, sb3_maddpg.zoo.cli)."""

import pathlib
import shutil
import warnings

import pytest
from stable_baselines3.common.callbacks import BaseCallback
from test_resume import fingerprint

from sb3_maddpg import MADDPG
from sb3_maddpg.common.persistence.plain import PickleRequiredError
from sb3_maddpg.zoo import cli

ENV = "sb3_maddpg/SimpleSpread-v0"
DASHED = "sb3_maddpg-SimpleSpread-v0"
# One env and an update every 4 steps (the entry steps 64 batched worlds with an update per vector step), its
# falling learning rate kept: the budgets below are whole rollouts of that shape.
TINY = ["n_envs:1", "train_freq:4", "learning_starts:30", "batch_size:16", "buffer_size:1000"]
TINY += ["policy_kwargs:'dict(net_arch=[16])'"]
DATA = pathlib.Path(__file__).parent / "data"


class Crash(Exception):
    pass


class CrashAt110(BaseCallback):
    """Ends the run abruptly at step 110, as a kill would (no final save)."""

    def _on_step(self) -> bool:
        if self.num_timesteps == 110:
            raise Crash
        return True


class CrashPast110(BaseCallback):
    """As :class:`CrashAt110`, for several envs (``num_timesteps`` goes up by ``n_envs``)."""

    def _on_step(self) -> bool:
        if self.num_timesteps >= 110:
            raise Crash
        return True


def train(log_folder, *args):
    cli.main(["train", "--env", ENV, "-f", str(log_folder), "--seed", "0", *map(str, args)])


def final_model(log_folder, run):
    return MADDPG.load(log_folder / "maddpg" / f"{DASHED}_{run}" / f"{DASHED}.zip")


def test_resume_continues_a_crashed_run_to_the_same_budget_and_bits(tmp_path):
    common = ["-n", 150, "--save-freq", 50, "-params", *TINY]
    train(tmp_path / "uninterrupted", *common)
    with pytest.raises(Crash):
        train(tmp_path / "crashed", *common[: -len(TINY)], "callback:'test_resume_cli.CrashAt110'", *TINY)
    run = tmp_path / "crashed" / "maddpg" / f"{DASHED}_1"
    assert not (run / f"{DASHED}.zip").exists() and (run / "rl_model_100_steps.zip").exists()
    train(tmp_path / "crashed", *common, "--resume")
    resumed, reference = final_model(tmp_path / "crashed", 2), final_model(tmp_path / "uninterrupted", 1)
    # The YAML's train_freq is 4: both runs end with the rollout that passes 150 (SB3's loop).
    assert resumed.num_timesteps == reference.num_timesteps == 152
    assert fingerprint(resumed) == fingerprint(reference)


def test_a_crashed_run_on_batched_envs_resumes_to_the_same_bits(tmp_path):
    """``n_envs: 4``: the CLI steps a BatchedVecEnv of 4 worlds (one Monitor file), its state in the checkpoints."""
    common = ["-n", 160, "--save-freq", 48, "-params", *TINY, "n_envs:4"]
    train(tmp_path / "uninterrupted", *common)
    with pytest.raises(Crash):
        train(tmp_path / "crashed", *common, "callback:'test_resume_cli.CrashPast110'")
    run = tmp_path / "crashed" / "maddpg" / f"{DASHED}_1"
    assert (run / "0.monitor.csv").exists() and not (run / "1.monitor.csv").exists()  # batched, not 4 single envs
    assert not (run / f"{DASHED}.zip").exists() and (run / "rl_model_96_steps.zip").exists()
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*bit-identical")  # the worlds are brought back exactly
        train(tmp_path / "crashed", *common, "--resume")
    resumed, reference = final_model(tmp_path / "crashed", 2), final_model(tmp_path / "uninterrupted", 1)
    assert resumed.num_timesteps == reference.num_timesteps >= 160
    assert fingerprint(resumed) == fingerprint(reference)


def test_i_loads_only_the_models_own_buffer_and_counts_on(tmp_path):
    train(tmp_path / "logs", "-n", 100, "--save-freq", 48, "--save-replay-buffer", "-params", *TINY)
    run = tmp_path / "logs" / "maddpg" / f"{DASHED}_1"
    # A checkpoint beside the final replay_buffer.pkl (step 100): its own buffer is the one taken.
    train(tmp_path / "logs", "-n", 20, "-i", run / "rl_model_48_steps.zip", "-params", *TINY)
    assert final_model(tmp_path / "logs", 2).num_timesteps == 68  # 48 + 20: counted on, no new warm-up
    lone = tmp_path / "lone"
    lone.mkdir()
    shutil.copy(run / "rl_model_48_steps.zip", lone / "model.zip")
    shutil.copy(run / "replay_buffer.pkl", lone / "replay_buffer.pkl")
    with pytest.raises(ValueError, match="saved at step 100, but this model is at step 48"):
        train(tmp_path / "logs", "-n", 20, "-i", lone / "model.zip", "-params", *TINY)


def test_allow_pickle_opts_in_for_a_legacy_model(tmp_path):
    with pytest.raises(PickleRequiredError, match="--allow-pickle"):
        train(tmp_path / "logs", "-n", 10, "-i", DATA / "legacy_maddpg.zip", "-params", *TINY)
    train(tmp_path / "logs", "-n", 12, "-i", DATA / "legacy_maddpg.zip", "--allow-pickle", "-params", *TINY)
    assert final_model(tmp_path / "logs", 2).num_timesteps == 52  # the legacy model's 40, and 12 more


def test_resume_takes_a_given_checkpoint(tmp_path):
    train(tmp_path / "logs", "-n", 60, "--save-freq", 28, "-params", *TINY)
    run = tmp_path / "logs" / "maddpg" / f"{DASHED}_1"
    train(tmp_path / "logs", "-n", 60, "--resume", run / "rl_model_28_steps.zip", "-params", *TINY)
    assert final_model(tmp_path / "logs", 2).num_timesteps == 60 and not list(run.glob(".*.tmp"))


def test_resume_without_a_checkpoint_says_how_to_make_one(tmp_path):
    with pytest.raises(SystemExit, match="No resumable checkpoint.*--save-freq"):
        train(tmp_path / "logs", "-n", 10, "--resume")
    with pytest.raises(SystemExit, match="either --resume or -i"):
        train(tmp_path / "logs", "-n", 10, "--resume", "-i", "x.zip")
