"""The vectorised particle world against mpe2's physics, its single and batched forms, and its action encoding."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_maddpg.envs.particle import (
    DEFAULT_SENSITIVITY,
    ParticleWorld,
    continuous_to_force,
    continuous_to_message,
    discrete_to_force,
    discrete_to_message,
    movement_action_space,
)
from sb3_maddpg.envs.particle.batch import BatchedParticleWorld

mpe2 = pytest.importorskip("mpe2")


def _mpe_positions(mpe_world) -> np.ndarray:
    return np.array([e.state.p_pos for e in mpe_world.agents + mpe_world.landmarks])


def _sensitivity(mpe_world) -> np.ndarray:
    return np.array([DEFAULT_SENSITIVITY if a.accel is None else a.accel for a in mpe_world.agents])


def _run_against_mpe(module, continuous: bool, steps: int = 50, seed: int = 0, **kwargs) -> int:
    """Step mpe2 and a copy of its world side by side; return how many agent pairs ever touched."""
    par_env = module.parallel_env(max_cycles=steps + 5, continuous_actions=continuous, **kwargs)
    par_env.reset(seed=seed)
    mpe_world = par_env.unwrapped.world
    world = ParticleWorld.from_mpe(mpe_world)
    sensitivity = _sensitivity(mpe_world)
    rng = np.random.default_rng(seed)
    touches = 0
    for _ in range(steps):
        agents = par_env.agents
        if continuous:
            acts = rng.uniform(0.0, 1.0, (len(agents), 5)).astype(np.float32)
            par_env.step({a: acts[i] for i, a in enumerate(agents)})
            world.step(continuous_to_force(acts, sensitivity))
        else:
            acts = rng.integers(0, 5, len(agents))
            par_env.step({a: int(acts[i]) for i, a in enumerate(agents)})
            world.step(discrete_to_force(acts, sensitivity))
        np.testing.assert_allclose(world.pos, _mpe_positions(mpe_world), rtol=0, atol=1e-6)
        touches += int(world.agent_collisions().sum()) // 2
    par_env.close()
    return touches


@pytest.mark.parametrize("continuous", [True, False])
def test_matches_mpe2_simple_spread(continuous: bool) -> None:
    from mpe2 import simple_spread_v3

    _run_against_mpe(simple_spread_v3, continuous, N=3)


def test_matches_mpe2_with_collisions() -> None:
    """Six big agents (size 0.15) in a 2x2 box collide often: the contact forces must match too."""
    from mpe2 import simple_spread_v3

    touches = _run_against_mpe(simple_spread_v3, continuous=True, N=6, seed=3)
    assert touches > 0, "the test should exercise collisions"


def test_matches_mpe2_obstacles_accel_and_max_speed() -> None:
    """simple_tag has per-agent accel and max_speed and immovable colliding obstacles."""
    from mpe2 import simple_tag_v3

    _run_against_mpe(simple_tag_v3, continuous=True, seed=1)
    _run_against_mpe(simple_tag_v3, continuous=False, seed=2)


def test_immovable_entities_stay_put_and_push() -> None:
    world = ParticleWorld(n_agents=1, n_landmarks=1, size=0.1)
    world.pos[:] = [[0.0, 0.0], [0.15, 0.0]]  # overlapping by 0.05
    world.step(np.zeros((1, 2)))
    world.step(np.zeros((1, 2)))
    assert world.pos[1].tolist() == [0.15, 0.0]
    assert world.pos[0, 0] < 0.0, "the obstacle must push the agent away (to -x)"
    assert world.pos[0, 1] == 0.0


def test_integration_step_by_hand() -> None:
    """One step from rest: p unchanged (old velocity is 0), v = u / m * dt; next step p += v * dt."""
    world = ParticleWorld(n_agents=1, mass=2.0, collide=False)
    world.step(np.array([[4.0, -2.0]]))
    assert world.pos[0].tolist() == [0.0, 0.0]
    np.testing.assert_allclose(world.vel[0], [0.2, -0.1])
    world.step(np.zeros((1, 2)))
    np.testing.assert_allclose(world.pos[0], [0.02, -0.01])
    np.testing.assert_allclose(world.vel[0], [0.15, -0.075])  # damping 0.25


def test_max_speed_caps_velocity() -> None:
    world = ParticleWorld(n_agents=2, collide=False, max_speed=np.array([0.1, np.inf]))
    world.step(np.array([[30.0, 40.0], [30.0, 40.0]]))
    np.testing.assert_allclose(np.linalg.norm(world.vel, axis=1), [0.1, 5.0])


def test_coincident_agents_get_no_nan() -> None:
    world = ParticleWorld(n_agents=2)
    world.step(np.zeros((2, 2)))
    assert np.isfinite(world.pos).all() and np.isfinite(world.vel).all()


@pytest.mark.parametrize("form", ["single", "batched"])
def test_coincident_entities_get_finite_forces(form: str) -> None:
    """Two entities at the same (non-zero) position push each other with exactly zero force, in both forms.

    mpe2 divides by their zero distance (NaN); the one contact force guards it, and a third
    entity nearby still pushes both as it would without the guard.
    """
    pos = np.array([[0.3, -0.2], [0.3, -0.2], [0.36, -0.2]])
    if form == "single":
        world = ParticleWorld(n_agents=3)
        world.pos = pos
        batch = world.batch
    else:
        batch = BatchedParticleWorld(n_envs=4, n_agents=3)
        batch.pos[:] = pos
    forces = batch.contact_forces()  # pairs (0, 1), (0, 2), (1, 2)
    assert np.isfinite(forces).all()
    np.testing.assert_array_equal(forces[:, 0], 0.0)
    np.testing.assert_array_equal(forces[:, 1], forces[:, 2])
    assert (forces[:, 1, 0] < 0.0).all(), "the third entity must still push the coincident two (to -x)"
    for _ in range(3):
        if form == "single":
            world.step(np.zeros((3, 2)))
        else:
            batch.step(np.zeros((4, 3, 2)))
        assert np.isfinite(batch.pos).all() and np.isfinite(batch.vel).all()
    np.testing.assert_array_equal(batch.pos[:, 0], batch.pos[:, 1])  # pushed alike, they stay together


def test_single_world_is_the_batch_of_one() -> None:
    """ParticleWorld steps through BatchedParticleWorld: the same state, bit for bit, and views of it."""
    rng = np.random.default_rng(5)
    kwargs = {"n_agents": 4, "n_landmarks": 2, "size": 0.2, "max_speed": np.array([0.5, 1, 2, np.inf, 1, 1])}
    single, batch = ParticleWorld(**kwargs), BatchedParticleWorld(n_envs=3, **kwargs)
    start = rng.uniform(-0.3, 0.3, (6, 2))
    single.pos = start
    batch.pos[:] = start
    for _ in range(20):
        u = rng.uniform(-5, 5, (4, 2))
        single.step(u)
        batch.step(np.repeat(u[None], 3, axis=0))
        for k in range(3):
            np.testing.assert_array_equal(single.pos, batch.pos[k])
            np.testing.assert_array_equal(single.vel, batch.vel[k])
    assert np.shares_memory(single.pos, single.batch.pos)


def test_action_noise_uses_the_world_generator() -> None:
    worlds = [ParticleWorld(n_agents=3, collide=False, u_noise=0.5, rng=np.random.default_rng(7)) for _ in range(2)]
    for w in worlds:
        w.step(np.zeros((3, 2)))
    np.testing.assert_array_equal(worlds[0].vel, worlds[1].vel)
    assert np.abs(worlds[0].vel).sum() > 0


def test_action_encoding() -> None:
    acts = np.array([[0.9, 0.1, 0.6, 0.0, 1.0], [0.0, 1.0, 0.0, 0.5, 0.5]], dtype=np.float32)
    np.testing.assert_allclose(continuous_to_force(acts), [[2.5, 5.0], [-5.0, 0.0]], atol=1e-6)
    np.testing.assert_allclose(continuous_to_force(acts, np.array([1.0, 2.0])), [[0.5, 1.0], [-2.0, 0.0]], atol=1e-6)
    np.testing.assert_array_equal(discrete_to_force(np.arange(5)), [[0, 0], [-5, 0], [5, 0], [0, -5], [0, 5]])
    assert movement_action_space(True).shape == (5,)
    assert movement_action_space(False).n == 5
    assert movement_action_space(False, dim_c=3).n == 15


def test_message_encoding() -> None:
    np.testing.assert_array_equal(discrete_to_message(np.array([0, 7, 14]), 3), [[1, 0, 0], [0, 1, 0], [0, 0, 1]])
    np.testing.assert_array_equal(discrete_to_force(np.array([7])), [[5.0, 0.0]])
    acts = np.array([[0, 0, 0, 0, 0, 0.25, 0.75]])
    np.testing.assert_array_equal(continuous_to_message(acts, 2), [[0.25, 0.75]])
    world = ParticleWorld(n_agents=2, dim_c=2, silent=np.array([False, True]), collide=False)
    world.step(np.zeros((2, 2)), np.array([[0.25, 0.75], [1.0, 1.0]]))
    np.testing.assert_array_equal(world.comm, [[0.25, 0.75], [0.0, 0.0]])


def test_bad_arguments_are_explained() -> None:
    with pytest.raises(ValueError, match="shape"):
        ParticleWorld(n_agents=2).step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="damping"):
        ParticleWorld(n_agents=1, damping=2.0)
    with pytest.raises(ValueError, match="size"):
        ParticleWorld(n_agents=2, size=np.ones(3))
    with pytest.raises(ValueError, match="continuous actions"):
        continuous_to_force(np.zeros((2, 3)))
