"""The batched MPE scenarios against mpe2: the same start states, actions and episodes give the same worlds.

Each case steps ``make_vec_env(id, n_envs=3, seed=s)`` (the batched form) beside SB3's
``make_vec_env`` of the single envs (mpe2 under :class:`JointEnv`, ``Monitor`` and
``DummyVecEnv``, seeded ``s + k``) with the same random actions, through several episodes
and their automatic resets. After every step the float64 world state (positions, velocities,
messages) must agree with mpe2's to 1e-9, and observations, rewards, dones, metrics, terminal
observations and Monitor's episode records to 1e-5.
"""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env

from sb3_maddpg import make_vec_env
from sb3_maddpg.common.vec_env import BatchedVecEnv

pytest.importorskip("mpe2")

SCENARIOS = {
    "SimpleSpeakerListener-v0": {},
    "SimpleSpread-v0": {},
    "SimplePush-v0": {},
    "SimpleAdversary-v0": {},
    "SimpleTag-v0": {},
    "SimpleCrypto-v0": {},
}
N_ENVS, STEPS = 3, 500  # 500 steps of each world: 20 episodes of 25 steps
WORLD_TOL, VALUE_TOL = 1e-9, 1e-5


def _mpe2_state(dummy, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    world = dummy.envs[k].unwrapped.par_env.world
    entities = world.agents + world.landmarks
    pos = np.array([e.state.p_pos for e in entities])
    vel = np.array([e.state.p_vel for e in entities])
    comm = np.array([a.state.c for a in world.agents], dtype=np.float64).reshape(len(world.agents), world.dim_c)
    return pos, vel, comm


def _random_actions(rng: np.random.Generator, venv, discrete: bool) -> np.ndarray:
    space = venv.action_space
    if discrete:
        return rng.integers(0, space.nvec, (venv.num_envs, *space.shape))
    # Some actions out of the box, to exercise the clipping.
    return rng.uniform(-0.2, 1.2, (venv.num_envs, *space.shape)).astype(np.float32)


def _assert_info_equal(info: dict, expected: dict) -> None:
    assert info.keys() == expected.keys()
    for key, value in expected.items():
        if key == "episode":
            assert info[key]["l"] == value["l"]
            # The batch adds float32 rewards, Monitor Python floats: a return of -500 differs in its 8th digit.
            assert info[key]["r"] == pytest.approx(value["r"], rel=1e-6, abs=VALUE_TOL)
        elif key == "metrics":
            assert info[key].keys() == value.keys()
            for name, number in value.items():
                assert info[key][name] == pytest.approx(number, abs=VALUE_TOL), name
        elif key == "team_episode_returns":  # {team: return}, summed as the episode's return is
            assert info[key].keys() == value.keys()
            for team, total in value.items():
                assert info[key][team] == pytest.approx(total, rel=1e-6, abs=VALUE_TOL), team
        elif key.startswith("team_return/"):
            assert info[key] == pytest.approx(value, rel=1e-6, abs=VALUE_TOL), key
        else:
            np.testing.assert_allclose(np.asarray(info[key], float), np.asarray(value, float), atol=VALUE_TOL)


def run_against_mpe2(name: str, continuous: bool, seed: int, steps: int = STEPS, **kwargs) -> dict[str, float]:
    env_id = f"sb3_maddpg/{name}"
    env_kwargs = {**SCENARIOS.get(name, {}), **kwargs, "continuous_actions": continuous}
    batched = make_vec_env(env_id, n_envs=N_ENVS, seed=seed, env_kwargs=env_kwargs)
    dummy = sb3_make_vec_env(env_id, n_envs=N_ENVS, seed=seed, env_kwargs=env_kwargs)
    assert isinstance(batched, BatchedVecEnv)
    assert batched.observation_space == dummy.observation_space and batched.action_space == dummy.action_space
    np.testing.assert_array_equal(batched.reset(), dummy.reset())
    for k in range(N_ENVS):
        _assert_info_equal(batched.reset_infos[k], dummy.reset_infos[k])
    rng = np.random.default_rng(seed)
    world = batched.batch.world
    worst = {"world": 0.0, "obs": 0.0, "episodes": 0, "contacts": 0.0}
    for _ in range(steps):
        actions = _random_actions(rng, batched, not continuous)
        obs, team, dones, infos = batched.step(actions)
        obs_d, team_d, dones_d, infos_d = dummy.step(actions)
        # The batch has reset the ended worlds: compare with the single envs' new episodes.
        for k in range(N_ENVS):
            pos, vel, comm = _mpe2_state(dummy, k)
            for ours, theirs in ((world.pos[k], pos), (world.vel[k], vel), (world.comm[k], comm)):
                np.testing.assert_allclose(ours, theirs, rtol=0, atol=WORLD_TOL)
                worst["world"] = max(worst["world"], float(np.abs(ours - theirs).max(initial=0.0)))
        np.testing.assert_allclose(obs, obs_d, rtol=0, atol=VALUE_TOL)
        worst["obs"] = max(worst["obs"], float(np.abs(obs - obs_d).max()))
        np.testing.assert_allclose(team, team_d, rtol=0, atol=VALUE_TOL)
        np.testing.assert_array_equal(dones, dones_d)
        for info, info_d in zip(infos, infos_d, strict=True):
            _assert_info_equal(info, info_d)
        worst["episodes"] += int(dones.sum())
        worst["contacts"] += sum(
            info["metrics"].get("collisions_step", info["metrics"].get("touches_step", 0.0)) for info in infos
        )
        for k in np.flatnonzero(dones):
            _assert_info_equal(batched.reset_infos[k], dummy.reset_infos[k])
    batched.close()
    dummy.close()
    return worst


@pytest.mark.parametrize("continuous", [True, False], ids=["continuous", "discrete"])
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_equal_to_mpe2(name: str, continuous: bool) -> None:
    worst = run_against_mpe2(name, continuous, seed=11)
    assert worst["episodes"] >= 3 * N_ENVS, "the test should cross several episodes"
    if name in ("SimpleSpread-v0", "SimpleTag-v0"):
        assert worst["contacts"] > 0, "the test should exercise the contact forces"


@pytest.mark.parametrize(
    ("name", "kwargs"),
    [
        ("SimpleSpread-v0", {"N": 6, "local_ratio": 0.3}),
        ("SimpleTag-v0", {"num_good": 2, "num_adversaries": 4, "num_obstacles": 3}),
        ("SimpleAdversary-v0", {"N": 3}),
        ("SimpleSpread-v0", {"terminate_on_success": True, "max_cycles": 40}),
        ("SimpleTag-v0", {"terminate_on_success": True}),
    ],
)
def test_equal_to_mpe2_with_options(name: str, kwargs: dict) -> None:
    run_against_mpe2(name, continuous=True, seed=3, steps=60, **kwargs)


def test_twenty_agents_equal_to_mpe2() -> None:
    """N = 20: the contact table (190 pairs, 19 partners each) sums in mpe2's order."""
    worst = run_against_mpe2("SimpleSpread-v0", continuous=True, seed=5, steps=30, N=20)
    assert worst["contacts"] > 0


def _batched(name: str = "SimpleSpread-v0", n_envs: int = 4, **env_kwargs):
    venv = make_vec_env(f"sb3_maddpg/{name}", n_envs=n_envs, seed=0, env_kwargs=env_kwargs)
    venv.reset()
    return venv


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_action_names_agent_and_world_and_steps_nothing(bad: float) -> None:
    venv = _batched()
    actions = np.full((4, *venv.action_space.shape), 0.5, dtype=np.float32)
    venv.step(actions)
    world = venv.batch.world
    before = world.pos.copy(), world.vel.copy(), venv.batch._steps.copy()
    actions[2, 1, 3] = bad
    with pytest.raises(ValueError, match=r"agent 'agent_1' in world 2 is NaN or inf"):
        venv.step(actions)
    for now, then in zip((world.pos, world.vel, venv.batch._steps), before, strict=True):
        np.testing.assert_array_equal(now, then)
    actions[2, 1, 3] = 0.5
    venv.step(actions)  # and the worlds go on
    assert (venv.batch._steps == 2).all()


def test_wrong_shapes_and_discrete_ranges_are_explained() -> None:
    venv = _batched()
    with pytest.raises(ValueError, match=r"Expected actions of shape \(4, 3, 5\)"):
        venv.step(np.zeros((4, 3, 4), dtype=np.float32))
    discrete = _batched("SimpleSpeakerListener-v0", continuous_actions=False)
    with pytest.raises(ValueError, match=r"agent 'speaker_0' in world 1 is out of range"):
        discrete.step(np.array([[0, 0], [3, 0], [0, 0], [0, 0]]))
    with pytest.raises(ValueError, match=r"agent 'listener_0' in world 0 is not an integer"):
        discrete.step(np.array([[0, 0.5], [0, 0], [0, 0], [0, 0]]))


def test_unknown_options_are_refused_by_the_batch() -> None:
    from sb3_maddpg.envs.mpe._batch import UnsupportedOption
    from sb3_maddpg.envs.mpe.batched import SimpleTagBatch

    with pytest.raises(UnsupportedOption, match="curriculum=True"):
        SimpleTagBatch(n_envs=2, curriculum=True)


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_render_and_world_envs_show_the_batch_state(name: str) -> None:
    env_id = f"sb3_maddpg/{name}"
    batched = make_vec_env(env_id, n_envs=2, seed=4, env_kwargs={"render_mode": "rgb_array"})
    dummy = sb3_make_vec_env(env_id, n_envs=2, seed=4, env_kwargs={"render_mode": "rgb_array"})
    batched.reset(), dummy.reset()
    rng = np.random.default_rng(0)
    for _ in range(7):
        actions = _random_actions(rng, batched, discrete=False)
        batched.step(actions), dummy.step(actions)
    frames, expected = batched.get_images(), dummy.get_images()
    for frame, frame_d in zip(frames, expected, strict=True):
        np.testing.assert_array_equal(frame, frame_d)
    # env_method reaches a single env holding world 1's state (here mpe2's state(): every observation).
    np.testing.assert_array_equal(batched.env_method("state", indices=[1])[0], dummy.envs[1].unwrapped.par_env.state())


def test_message_noise_is_drawn_per_world() -> None:
    from sb3_maddpg.envs.particle.batch import BatchedParticleWorld

    world = BatchedParticleWorld(n_envs=500, n_agents=2, dim_c=3, silent=[False, True], c_noise=0.2)
    world.pos[:, 1] = 1.0  # apart (coincident entities give mpe2's NaN contact force)
    world.step(np.zeros((500, 2, 2)), np.ones((500, 2, 3)))
    assert world.comm[:, 0].mean() == pytest.approx(1.0, abs=0.03)
    assert world.comm[:, 0].std() == pytest.approx(0.2, abs=0.02)
    np.testing.assert_array_equal(world.comm[:, 1], 0.0)  # silent


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_single_and_batched_metrics_are_one_computation(name: str) -> None:
    """The single env measures a batch's world (loaded into it) to the batch's bits: both call envs.mpe.metrics."""
    import sb3_maddpg.envs.mpe.batched as batched_module

    batch_class = getattr(batched_module, f"{name.removesuffix('-v0')}Batch")
    batch = batch_class(n_envs=4)
    batch.reset(seeds=[0, 1, 2, 3])
    rng = np.random.default_rng(1)
    env = batch.reference
    for _ in range(30):
        batch.step(rng.uniform(0.0, 1.0, (batch.n_envs, *batch.action_space.shape)).astype(np.float32))
        values = batch.measure()
        for index in range(batch.n_envs):
            single = env.tracker.measure(batch.load_into(env, index).world)
            assert single.keys() == values.keys()
            assert all(single[key] == values[key][index] for key in single), (index, single)
