"""A killed run resumes with nothing lost (sb3_maddpg.common.persistence.checkpoints)."""

import hashlib
import json
import os
import pathlib
import random
import signal
import subprocess
import sys
import textwrap
import time
import warnings
import zipfile

import numpy as np
import pytest
import torch as th
from conftest import SPEAKER_LISTENER, SPREAD
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

import sb3_maddpg
from sb3_maddpg import IDDPG, MADDPG
from sb3_maddpg.common.persistence import ResumableCheckpointCallback, checkpoints, latest_checkpoint, learn_to, resume
from sb3_maddpg.common.persistence.batch_state import batched_env_state, restore_batched_env_state
from sb3_maddpg.common.persistence.files import remove_stale_temporaries
from sb3_maddpg.common.vec_env import BatchedVecEnv
from sb3_maddpg.envs.registration import BATCHED_ENV_TABLE

ROVER = "sb3_maddpg/RoverDomain-v0"
TINY = dict(learning_starts=30, batch_size=16, buffer_size=1000, seed=3, policy_kwargs=dict(net_arch=[16]))


def digest(model) -> str:
    """A hash of every parameter and optimizer state: equal only when bit-identical."""
    h = hashlib.sha256()
    for _, value in sorted(model.policy.state_dict().items()):
        h.update(value.cpu().numpy().tobytes())
    for optimizer in model._optimizers():
        for state in optimizer.state_dict()["state"].values():
            for value in state.values():
                h.update(th.as_tensor(value).cpu().numpy().tobytes())
    return h.hexdigest()


def fingerprint(model) -> tuple:
    return model.num_timesteps, model._n_updates, digest(model)


def buffer_digest(model) -> str:
    """A hash of the replay buffer's arrays and position: equal only when it holds the same transitions."""
    h = hashlib.sha256()
    buffer = model.replay_buffer
    for name, value in sorted(vars(buffer).items()):
        if isinstance(value, np.ndarray):
            h.update(name.encode() + value.tobytes())
    h.update(f"{buffer.pos} {buffer.full}".encode())
    return h.hexdigest()


CASES = {
    # name: (algorithm, env id, env kwargs, n_envs, save_freq, VecNormalize, algorithm kwargs)
    "mid_episode": (MADDPG, SPREAD, {}, 1, 37, False, {}),
    "discrete_two_envs": (MADDPG, SPEAKER_LISTENER, {"continuous_actions": False}, 2, 23, False, {}),
    "vec_normalize_iddpg": (IDDPG, SPREAD, {}, 1, 25, True, {}),
    "ensembles": (MADDPG, SPREAD, {}, 1, 30, False, {"n_sub_policies": 2}),
    "ou_noise": (MADDPG, SPREAD, {}, 1, 30, False, {"noise_type": "ornstein-uhlenbeck"}),
    # Batched VecEnvs (sb3_maddpg.make_vec_env): 10-step episodes, so the checkpoints (before and after
    # learning_starts) fall mid-episode and worlds reset after the resume; the rover has global states.
    "batched_speaker_listener": (MADDPG, SPEAKER_LISTENER, {"max_cycles": 10}, 4, 7, False, {}),
    "batched_rover_vec_normalize": (IDDPG, ROVER, {"max_cycles": 10}, 3, 8, True, {}),
}
BATCHED = {"batched_speaker_listener", "batched_rover_vec_normalize"}


def make_env(env_id, env_kwargs, n_envs, normalize, batched=False):
    venv = (sb3_maddpg.make_vec_env if batched else make_vec_env)(env_id, n_envs=n_envs, env_kwargs=env_kwargs)
    assert isinstance(venv, BatchedVecEnv) == batched
    return VecNormalize(venv) if normalize else venv


@pytest.mark.parametrize("case", CASES)
def test_resuming_from_any_checkpoint_is_bit_identical(case, tmp_path):
    algo, env_id, env_kwargs, n_envs, save_freq, normalize, options = CASES[case]
    total = 100

    def env():
        return make_env(env_id, env_kwargs, n_envs, normalize, batched=case in BATCHED)

    def run(folder, model=None):
        model = model or algo("MlpPolicy", env(), **TINY, **options)
        callback = ResumableCheckpointCallback(save_freq, str(tmp_path / folder), keep_replay_buffers=None)
        model = learn_to(model, total, callback=callback)
        return (*fingerprint(model), buffer_digest(model))

    uninterrupted = run("full")
    saved = sorted((tmp_path / "full").glob("rl_model_*_steps.zip"), key=lambda p: int(p.name.split("_")[2]))
    assert len(saved) == total // (save_freq * n_envs)
    for path in saved[:2]:
        with warnings.catch_warnings():
            warnings.filterwarnings("error", message=".*bit-identical")  # every env is brought back exactly
            model = resume(path, env())
        assert model.num_timesteps == int(path.name.split("_")[2])  # counted on, not from 0
        assert run(f"resumed_{path.stem}", model) == uninterrupted, path.name


CHILD = textwrap.dedent(
    """
    import os
    import sys
    import torch as th
    from stable_baselines3.common.env_util import make_vec_env
    import sb3_maddpg
    from sb3_maddpg import MADDPG
    from sb3_maddpg.common.persistence import ResumableCheckpointCallback, learn_to, resume
    th.set_num_threads(1)
    folder, total, save_freq, kwargs = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), eval(sys.argv[4])
    n_envs = int(os.environ.get("CHILD_N_ENVS", "1"))
    make = sb3_maddpg.make_vec_env if n_envs > 1 else make_vec_env  # more envs: one batched VecEnv
    env = make("sb3_maddpg/SimpleSpread-v0", n_envs)
    model = resume(folder, env) if "--resume" in sys.argv else MADDPG("MlpPolicy", env, **kwargs)
    learn_to(model, total, callback=ResumableCheckpointCallback(save_freq, folder))
    model.save(folder + "/final.zip")
    """
)


def run_child(folder, total, save_freq, *extra, n_envs=1):
    return subprocess.Popen(
        [sys.executable, "-c", CHILD, str(folder), str(total), str(save_freq), repr(TINY), *extra],
        env={**os.environ, "PYTHONHASHSEED": "0", "CHILD_N_ENVS": str(n_envs)},
    )


def test_a_run_killed_at_a_random_moment_resumes_to_the_same_result(tmp_path):
    """SIGKILL at a random moment (mid-save included), then resume: same steps, updates and bits."""
    kill_and_resume(tmp_path, total=200, save_freq=20)  # checkpoints mid-episode too (MPE episodes are 25 steps)


def test_a_run_on_batched_envs_killed_at_a_random_moment_resumes_to_the_same_result(tmp_path):
    """The same with one BatchedVecEnv of 4 worlds: checkpoints every 7 steps of the 4 worlds, mid-episode."""
    kill_and_resume(tmp_path, total=400, save_freq=7, n_envs=4)


def kill_and_resume(tmp_path, total, save_freq, n_envs=1):
    kill_after = random.randint(1, total // (save_freq * n_envs) - 2)  # checkpoints written before the kill, at least
    child = run_child(tmp_path, total, save_freq, n_envs=n_envs)
    deadline = time.monotonic() + 600  # a hung run, not a slow machine (a loaded one took over 120 s)
    while len(list(tmp_path.glob("rl_model_*_steps.zip"))) < kill_after and child.poll() is None:
        assert time.monotonic() < deadline, f"no {kill_after} checkpoints in 600 s"
        time.sleep(0.01)
    time.sleep(random.uniform(0.0, 0.05))
    killed = child.poll() is None
    child.send_signal(signal.SIGKILL)
    child.wait()
    assert killed, "the run ended before it could be killed: raise total"
    assert not (tmp_path / "final.zip").exists()
    resumed = run_child(tmp_path, total, save_freq, "--resume", n_envs=n_envs)
    assert resumed.wait(timeout=300) == 0
    assert not list(tmp_path.glob(".*.tmp"))  # whatever the kill left was removed
    model = MADDPG("MlpPolicy", (sb3_maddpg.make_vec_env if n_envs > 1 else make_vec_env)(SPREAD, n_envs), **TINY)
    learn_to(model, total, callback=ResumableCheckpointCallback(save_freq, str(tmp_path / "uninterrupted")))
    assert fingerprint(MADDPG.load(tmp_path / "final.zip")) == fingerprint(model)


class KilledMidSave(ResumableCheckpointCallback):
    """Dies (SIGKILL, no clean-up) after writing the second checkpoint's replay buffer temporary."""

    def save(self):
        if self.num_timesteps == 2 * self.save_freq:
            from sb3_maddpg.common.persistence import replay_buffers as persistence

            original = persistence.write_buffer_file

            def write_then_die(file, *args, **kwargs):
                original(file, *args, **kwargs)
                os.kill(os.getpid(), signal.SIGKILL)

            persistence.write_buffer_file = write_then_die
        return super().save()


def test_a_write_killed_midway_leaves_the_last_checkpoint_and_its_temporary_is_removed(tmp_path):
    script = CHILD.replace("ResumableCheckpointCallback(save_freq", "KilledMidSave(save_freq").replace(
        "import sys\n", "import sys\nfrom test_resume import KilledMidSave\n"
    )
    tests = pathlib.Path(__file__).parent
    child = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path), "150", "25", repr(TINY)],
        env={**os.environ, "PYTHONPATH": f"{tests}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"},
    )
    assert child.returncode == -signal.SIGKILL
    (stale,) = tmp_path.glob(".*.tmp")  # the buffer's temporary, never renamed into place
    assert latest_checkpoint(tmp_path).name == "rl_model_25_steps.zip"
    model = resume(tmp_path, make_vec_env(SPREAD))
    assert not stale.exists() and model.num_timesteps == 25
    learn_to(model, 150)
    reference = learn_to(MADDPG("MlpPolicy", make_vec_env(SPREAD), **TINY), 150)
    assert fingerprint(model) == fingerprint(reference)


def test_stale_temporaries_go_at_the_next_save_and_live_ones_stay(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".rl_model_25_steps.zip.{dead.pid}.tmp"
    live = tmp_path / f".rl_model_25_steps.zip.{os.getppid()}.tmp"
    stale.write_bytes(b"x" * 100)
    live.write_bytes(b"x")
    MADDPG("MlpPolicy", SPREAD, **TINY).save(tmp_path / "rl_model_25_steps.zip")
    assert not stale.exists() and live.exists()
    assert remove_stale_temporaries(tmp_path) == []


def test_checkpoints_hold_everything_and_plain_model_files_are_refused(tmp_path):
    model = MADDPG("MlpPolicy", make_vec_env(SPREAD), **TINY)
    callback = ResumableCheckpointCallback(25, str(tmp_path), keep_replay_buffers=1)
    learn_to(model, 100, callback=callback)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [*(f"rl_model_{n}_steps.zip" for n in (100, 25, 50, 75)), "rl_model_replay_buffer_100_steps.pkl"]
    with zipfile.ZipFile(tmp_path / "rl_model_100_steps.zip") as zf:
        assert {"policy.pth", "actor.optimizer.pth", "critic.optimizer.pth", checkpoints.RESUME_MEMBER} <= set(
            zf.namelist()
        )
    assert latest_checkpoint(tmp_path).name == "rl_model_100_steps.zip"  # the others lost their buffers
    with pytest.raises(FileNotFoundError, match="replay buffer of .* is gone"):
        resume(tmp_path / "rl_model_50_steps.zip", make_vec_env(SPREAD))
    model.save(tmp_path / "plain_7_steps.zip")
    with pytest.raises(ValueError, match="not a resumable checkpoint"):
        resume(tmp_path / "plain_7_steps.zip", make_vec_env(SPREAD))
    with pytest.raises(FileNotFoundError, match="No resumable checkpoint"):
        resume(tmp_path / "empty_folder_that_is_made", make_vec_env(SPREAD)) if (
            tmp_path / "empty_folder_that_is_made"
        ).mkdir() is None else None


def test_an_env_that_cannot_be_replayed_warns_and_goes_on_from_its_state(tmp_path):
    model = MADDPG("MlpPolicy", make_vec_env(SPREAD), **{**TINY, "seed": None})  # unseeded first episode
    learn_to(model, 20, callback=ResumableCheckpointCallback(10, str(tmp_path)))
    with pytest.warns(UserWarning, match="not bit-identical"):
        resumed = resume(tmp_path / "rl_model_10_steps.zip", make_vec_env(SPREAD))
    assert resumed.num_timesteps == 10 and resumed.replay_buffer.size() == 10
    learn_to(resumed, 30)
    assert resumed.num_timesteps == 30


def test_a_batched_env_state_is_refused_by_another_env_with_a_warning_that_says_why(tmp_path):
    def batched(n_envs=4, **env_kwargs):
        return sb3_maddpg.make_vec_env(SPEAKER_LISTENER, n_envs=n_envs, env_kwargs={"max_cycles": 10, **env_kwargs})

    # No buffer: a buffer of other envs is refused on its own (tests/test_validation.py), before the env state.
    callback = ResumableCheckpointCallback(5, str(tmp_path), save_replay_buffer=False)
    learn_to(MADDPG("MlpPolicy", batched(), **TINY), 40, callback=callback)
    checkpoint = tmp_path / "rl_model_20_steps.zip"
    refusals = [
        (batched(n_envs=2), "number of worlds is 4, this env's 2"),
        (batched(max_cycles=12), "made with .*'max_cycles': 10.*, this one with .*'max_cycles': 12"),
        (batched(team_reward="sum"), "team reward is 'mean', this env's 'sum'"),
        (make_vec_env(SPEAKER_LISTENER, n_envs=4), "no episode record of every env .*a batched VecEnv"),
    ]
    for env, why in refusals:
        with pytest.warns(UserWarning, match=f"{why}.*start new episodes, and the run is not bit-identical"):
            resumed = resume(checkpoint, env)
        assert resumed._last_obs is None  # SB3 resets the env
    learn_to(resumed, 60)  # the run goes on from fresh episodes
    assert resumed.num_timesteps == 60
    single = tmp_path / "single"
    callback = ResumableCheckpointCallback(5, str(single), save_replay_buffer=False)
    learn_to(MADDPG("MlpPolicy", make_vec_env(SPEAKER_LISTENER, n_envs=4), **TINY), 20, callback=callback)
    with pytest.warns(UserWarning, match="holds no state of a batched VecEnv .*not bit-identical"):
        resume(single / "rl_model_20_steps.zip", batched())


@pytest.mark.parametrize("name", sorted(BATCHED_ENV_TABLE))
def test_a_batched_env_state_is_plain_json_written_in_place_and_steps_on_as_the_original(name):
    def env():
        return sb3_maddpg.make_vec_env(f"sb3_maddpg/{name}", n_envs=3, seed=0, env_kwargs={"max_cycles": 10})

    def episodes(infos):
        return [{k: v for k, v in info["episode"].items() if k != "t"} for info in infos if "episode" in info]

    original, rng = env(), np.random.default_rng(0)
    low, high = original.action_space.low, original.action_space.high
    original.reset()
    for _ in range(7):  # mid-episode
        original.step(rng.uniform(low, high, (3, *low.shape)).astype(np.float32))
    saved = json.loads(json.dumps(batched_env_state(original)))  # JSON, read back with from_plain only
    restored = env()
    restored.reset()
    world = getattr(restored.batch, "world", None)  # the MPE scenarios' particle world
    positions = None if world is None else world.pos
    restore_batched_env_state(restored, saved)
    if world is not None:
        assert world.pos is positions and np.shares_memory(world.zpos, world.pos)  # views stay views
    assert np.array_equal(restored.batch.observe(), original.batch.observe())
    ended = 0
    for _ in range(15):  # across two episode ends of every world
        actions = rng.uniform(low, high, (3, *low.shape)).astype(np.float32)
        (*arrays, infos), (*arrays_2, infos_2) = original.step(actions), restored.step(actions)
        assert all(np.array_equal(a, b) for a, b in zip(arrays, arrays_2, strict=True))  # obs, rewards, dones
        assert episodes(infos) == episodes(infos_2)
        ended += len(episodes(infos))
    assert ended >= 6  # two per world (at steps 10 and 20), more where an episode ends early
