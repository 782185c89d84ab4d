"""The six MPE scenarios of the MADDPG paper, batched: ``n_envs`` worlds stepped in the same numpy calls.

Each class is the batched form of the single env of the same scenario (``simple_<name>_v0``):
the same keywords, spaces, observations, rewards, start states, metrics and episode ends, with
the worlds along a leading axis (see :mod:`sb3_maddpg.envs.mpe._batch` for the protocol and
the seeding). Observations and rewards follow mpe2 1.1's scenarios (MIT, Farama Foundation)
term by term; the equality is tested against mpe2 in ``tests/envs/test_mpe_batched.py``.

SB3 steps them through :class:`sb3_maddpg.common.vec_env.BatchedVecEnv`
(``sb3_maddpg.make_vec_env("sb3_maddpg/SimpleSpread-v0", n_envs=64)``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from . import (
    metrics,
    simple_adversary_v0,
    simple_crypto_v0,
    simple_push_v0,
    simple_speaker_listener_v0,
    simple_spread_v0,
    simple_tag_v0,
)
from ._batch import MPEBatch

#: The partial-observability, curriculum and benchmark options of mpe2, which the batched forms do not implement.
_MPE2_EXTRAS = {
    "benchmark_data": False,
    "curriculum": False,
    "num_agent_neighbors": None,
    "num_landmark_neighbors": None,
}


def _flat(array: np.ndarray) -> np.ndarray:
    """Complex positions ``(n_envs, n_agents, k)`` or reals ``(n_envs, n_agents, k, d)``, flat per agent."""
    if np.iscomplexobj(array):
        array = np.ascontiguousarray(array).view(np.float64)
    return array.reshape(*array.shape[:2], -1)


def _own_and_relative(batch: MPEBatch) -> list[np.ndarray]:
    """Every agent's velocity, position, the landmarks' and the other agents' relative positions (spread, tag)."""
    world, n = batch.world, batch.n_agents
    return [
        world.vel[:, :n],
        world.pos[:, :n],
        _flat(batch.cached("landmarks", lambda: batch.relative(slice(n, None), slice(0, n)))),
        _flat(batch.cached("others", batch.others_relative)),
    ]


def _closest(distances: np.ndarray, axis: int = -1) -> np.ndarray:
    return distances.min(axis=axis)


class SimpleSpreadBatch(MPEBatch):
    """Cooperative navigation (:mod:`~sb3_maddpg.envs.mpe.simple_spread_v0`), batched."""

    single_env_class = simple_spread_v0.raw_env
    tracker_class = simple_spread_v0.SpreadMetrics
    fixed_options: ClassVar[dict[str, Any]] = _MPE2_EXTRAS

    def setup(self, mpe_world: Any) -> None:
        n = self.n_agents
        self._local_ratio = float(self.reference._mpe2.local_ratio)
        self._terminate = bool(self.reference._mpe2.scenario.terminate_on_success)
        size = self.world.size[:n]
        self._reach = size[self._others] + size[:, None]  # (n, n - 1), mpe2's other.size + agent.size

    def _landmark_distances(self) -> np.ndarray:
        """``(n_envs, n_agents, n_landmarks)``."""
        n = self.n_agents
        return self.cached(
            "landmark_distances",
            lambda: self.distances(self.cached("landmarks", lambda: self.relative(slice(n, None), slice(0, n)))),
        )

    def _agent_collisions(self) -> np.ndarray:
        """``(n_envs, n, n - 1)`` bool: each agent's contacts with the others (mpe2's ``is_collision``)."""
        return self.cached(
            "collisions", lambda: self.distances(self.cached("others", self.others_relative)) < self._reach
        )

    def observe(self) -> np.ndarray:
        parts = [*_own_and_relative(self), _flat(np.take(self.world.comm, self._others, axis=1))]
        return self._padded([(slice(None), parts)])

    def rewards(self) -> np.ndarray:
        global_reward = -_closest(self._landmark_distances(), axis=1).sum(axis=1)
        local = -np.count_nonzero(self._agent_collisions(), axis=2).astype(np.float64)
        return global_reward[:, None] * (1 - self._local_ratio) + local * self._local_ratio

    def measure(self) -> dict[str, np.ndarray]:
        return metrics.spread_metrics(
            self._landmark_distances(), self._agent_collisions(), simple_spread_v0.CAPTURE_RADIUS
        )

    def is_terminal(self) -> np.ndarray | None:
        if not self._terminate:
            return super().is_terminal()
        closest = _closest(self._landmark_distances(), axis=1)
        return (closest < simple_spread_v0.CAPTURE_RADIUS).all(axis=1)


class SimpleTagBatch(MPEBatch):
    """Predator-prey (:mod:`~sb3_maddpg.envs.mpe.simple_tag_v0`), batched."""

    single_env_class = simple_tag_v0.raw_env
    tracker_class = simple_tag_v0.TagMetrics
    fixed_options: ClassVar[dict[str, Any]] = _MPE2_EXTRAS

    def start_box(self, low: np.ndarray, high: np.ndarray) -> None:
        low[self.world.n_agents :], high[self.world.n_agents :] = -0.9, 0.9  # obstacles

    def setup(self, mpe_world: Any) -> None:
        adversary = np.array([agent.adversary for agent in mpe_world.agents])
        self._adversaries, self._prey = np.flatnonzero(adversary), np.flatnonzero(~adversary)
        self._terminate = bool(self.reference._mpe2.scenario.terminate_on_success)
        size = self.world.size
        self._reach = size[self._prey, None] + size[None, self._adversaries]
        # The velocities each agent sees: the other agents' that are prey (mpe2's other_vel).
        self._roles = [
            (role, np.array([[j for j in self._others[i] if not adversary[j]] for i in role], dtype=np.intp))
            for role in (self._adversaries, self._prey)
            if len(role)
        ]

    def _touches(self) -> np.ndarray:
        """``(n_envs, n_prey, n_adversaries)`` bool: which prey a predator touches."""

        def touches() -> np.ndarray:
            z = self.world.zpos
            return self.distances(z[:, self._prey, None] - z[:, None, self._adversaries]) < self._reach

        return self.cached("touches", touches)

    def observe(self) -> np.ndarray:
        world, common = self.world, _own_and_relative(self)
        return self._padded(
            [
                (role, [part[:, role] for part in common] + [_flat(np.take(world.vel, seen, axis=1))])
                for role, seen in self._roles
            ]
        )

    def rewards(self) -> np.ndarray:
        touches = self._touches()
        rewards = np.empty((self.n_envs, self.n_agents))
        rewards[:, self._adversaries] = (10.0 * touches.sum(axis=(1, 2)))[:, None]
        x = np.abs(self.world.pos[:, self._prey])
        # mpe2's bound(): 0 below 0.9, 10 (x - 0.9) below 1, then min(exp(2x - 2), 10).
        bound = np.where(
            x < 0.9, 0.0, np.where(x < 1.0, (x - 0.9) * 10, np.minimum(np.exp(np.minimum(2 * x - 2, 3.0)), 10))
        )
        rewards[:, self._prey] = -10.0 * touches.sum(axis=2) - bound[..., 0] - bound[..., 1]
        return rewards

    def measure(self) -> dict[str, np.ndarray]:
        return metrics.tag_metrics(self._touches())

    def is_terminal(self) -> np.ndarray | None:
        if not self._terminate:
            return super().is_terminal()
        return self._touches().any(axis=2).all(axis=1)


class SimpleSpeakerListenerBatch(MPEBatch):
    """Cooperative communication (:mod:`~sb3_maddpg.envs.mpe.simple_speaker_listener_v0`), batched."""

    single_env_class = simple_speaker_listener_v0.raw_env
    tracker_class = simple_speaker_listener_v0.SpeakerListenerMetrics
    goal_draws = (3,)

    def setup(self, mpe_world: Any) -> None:
        self._colours = np.array([landmark.color for landmark in mpe_world.landmarks], dtype=np.float64)
        self._landmarks = np.arange(self.n_agents, self.world.n_entities)
        self._target = np.zeros(self.n_envs, dtype=np.intp)

    def place_goals(self, worlds: np.ndarray) -> None:
        self._target[worlds] = self.n_agents + self.goals[worlds, 0]

    def _listener_to_target(self) -> np.ndarray:
        pos = self.world.pos
        return pos[:, 1] - pos[np.arange(self.n_envs), self._target]

    def observe(self) -> np.ndarray:
        world = self.world
        speaker = [self._colours[self.goals[:, 0]][:, None]]
        listener = [
            world.vel[:, 1:2],
            _flat(self.relative(self._landmarks, slice(1, 2))),
            world.comm[:, None, 0],
        ]
        return self._padded([(slice(0, 1), speaker), (slice(1, 2), listener)])

    def rewards(self) -> np.ndarray:
        delta = self._listener_to_target()
        reward = -(np.square(delta[:, 0]) + np.square(delta[:, 1]))
        return np.repeat(reward[:, None], self.n_agents, axis=1)

    def measure(self) -> dict[str, np.ndarray]:
        world = self.world
        return metrics.speaker_listener_metrics(
            world.pos[:, 1],
            world.size[1],
            world.pos[:, self._landmarks],
            world.size[self._landmarks],
            self._target - self.n_agents,
        )


class _GoalLandmarkBatch(MPEBatch):
    """Scenarios with adversaries and one goal landmark drawn per episode (push, adversary)."""

    def setup(self, mpe_world: Any) -> None:
        adversary = np.array([agent.adversary for agent in mpe_world.agents])
        self._adversaries, self._good = np.flatnonzero(adversary), np.flatnonzero(~adversary)
        self._landmarks = np.arange(self.n_agents, self.world.n_entities)
        self._goal = np.zeros(self.n_envs, dtype=np.intp)

    def place_goals(self, worlds: np.ndarray) -> None:
        self._goal[worlds] = self.n_agents + self.goals[worlds, 0]

    def _goal_distances(self) -> np.ndarray:
        """``(n_envs, n_agents)``: each agent's distance to the goal landmark."""
        z = self.world.zpos
        return self.distances(z[:, : self.n_agents] - z[np.arange(self.n_envs), self._goal][:, None])

    def _other_positions(self) -> np.ndarray:
        return _flat(self.others_relative())


class SimplePushBatch(_GoalLandmarkBatch):
    """Keep-away (:mod:`~sb3_maddpg.envs.mpe.simple_push_v0`), batched."""

    single_env_class = simple_push_v0.raw_env
    tracker_class = simple_push_v0.PushMetrics
    goal_draws = (2,)

    def setup(self, mpe_world: Any) -> None:
        super().setup(mpe_world)
        self._landmark_colours = np.array([lm.color for lm in mpe_world.landmarks], dtype=np.float64).reshape(1, 1, -1)
        self._agent_colour = np.zeros((self.n_envs, 3))

    def place_goals(self, worlds: np.ndarray) -> None:
        super().place_goals(worlds)
        colour = np.full((len(worlds), 3), 0.25)
        colour[np.arange(len(worlds)), self.goals[worlds, 0] + 1] += 0.5  # mpe2: agent.color[goal.index + 1] += 0.5
        self._agent_colour[worlds] = colour

    def observe(self) -> np.ndarray:
        world, n = self.world, self.n_agents
        pos = world.pos
        landmarks = _flat(self.relative(self._landmarks, slice(0, n)))
        others = self._other_positions()
        good, adversaries = self._good, self._adversaries
        goal_rel = pos[np.arange(self.n_envs), self._goal][:, None] - pos[:, good]
        good_parts = [
            world.vel[:, good],
            goal_rel,
            np.repeat(self._agent_colour[:, None], len(good), axis=1),
            landmarks[:, good],
            np.broadcast_to(self._landmark_colours, (self.n_envs, len(good), self._landmark_colours.shape[-1])),
            others[:, good],
        ]
        adversary_parts = [world.vel[:, adversaries], landmarks[:, adversaries], others[:, adversaries]]
        return self._padded([(adversaries, adversary_parts), (good, good_parts)])

    def rewards(self) -> np.ndarray:
        distances = self._goal_distances()
        rewards = np.empty((self.n_envs, self.n_agents))
        rewards[:, self._good] = -distances[:, self._good]
        closest_good = distances[:, self._good].min(axis=1)
        rewards[:, self._adversaries] = closest_good[:, None] - distances[:, self._adversaries]
        return rewards

    def measure(self) -> dict[str, np.ndarray]:
        pos = self.world.pos
        goal = pos[np.arange(self.n_envs), self._goal]
        return metrics.push_metrics(pos[:, self._good], pos[:, self._adversaries], goal)


class SimpleAdversaryBatch(_GoalLandmarkBatch):
    """Physical deception (:mod:`~sb3_maddpg.envs.mpe.simple_adversary_v0`), batched."""

    single_env_class = simple_adversary_v0.raw_env
    tracker_class = simple_adversary_v0.AdversaryMetrics
    fixed_options: ClassVar[dict[str, Any]] = _MPE2_EXTRAS

    def __init__(self, n_envs: int = 1, N: int = 2, **kwargs: Any) -> None:
        self.goal_draws = (int(N),)
        super().__init__(n_envs=n_envs, N=N, **kwargs)

    def setup(self, mpe_world: Any) -> None:
        super().setup(mpe_world)
        self._reach = simple_adversary_v0.REACH_IN_SIZES * self.world.size[self._landmarks]

    def observe(self) -> np.ndarray:
        world, n = self.world, self.n_agents
        pos = world.pos
        landmarks = _flat(self.relative(self._landmarks, slice(0, n)))
        others = self._other_positions()
        good, adversaries = self._good, self._adversaries
        goal_rel = pos[np.arange(self.n_envs), self._goal][:, None] - pos[:, good]
        good_parts = [goal_rel, landmarks[:, good], others[:, good]]
        adversary_parts = [landmarks[:, adversaries], others[:, adversaries]]
        return self._padded([(adversaries, adversary_parts), (good, good_parts)])

    def rewards(self) -> np.ndarray:
        distances = self._goal_distances()
        rewards = np.empty((self.n_envs, self.n_agents))
        adversary_term = distances[:, self._adversaries].sum(axis=1)
        rewards[:, self._good] = (-distances[:, self._good].min(axis=1) + adversary_term)[:, None]
        rewards[:, self._adversaries] = -distances[:, self._adversaries]
        return rewards

    def measure(self) -> dict[str, np.ndarray]:
        pos, goal = self.world.pos, self._goal - self.n_agents
        return metrics.adversary_metrics(
            pos[:, self._good], pos[:, self._adversaries], pos[:, self._landmarks], goal, self._reach[goal]
        )


class SimpleCryptoBatch(MPEBatch):
    """Covert communication (:mod:`~sb3_maddpg.envs.mpe.simple_crypto_v0`), batched."""

    single_env_class = simple_crypto_v0.raw_env
    tracker_class = simple_crypto_v0.CryptoMetrics
    goal_draws = (2, 2)  # the goal landmark, then the key's landmark

    def setup(self, mpe_world: Any) -> None:
        agents = mpe_world.agents
        self._colours = np.array([lm.color for lm in mpe_world.landmarks], dtype=np.float64)
        self._eve = next(i for i, a in enumerate(agents) if a.adversary)
        self._bob = next(i for i, a in enumerate(agents) if not a.adversary and not a.speaker)
        self._alice = next(i for i, a in enumerate(agents) if a.speaker)

    def _goal_colour(self) -> np.ndarray:
        return self._colours[self.goals[:, 0]]

    def observe(self) -> np.ndarray:
        comm = self.world.comm
        key = self._colours[self.goals[:, 1]][:, None]
        message = comm[:, None, self._alice]
        return self._padded(
            [
                ([self._alice], [self._goal_colour()[:, None], key]),
                ([self._bob], [key, message]),
                ([self._eve], [message]),
            ]
        )

    def rewards(self) -> np.ndarray:
        comm, goal = self.world.comm, self._goal_colour()
        bob, eve = metrics.squared_error(comm[:, self._bob], goal), metrics.squared_error(comm[:, self._eve], goal)
        # mpe2 skips an all-zero message (its term is 0).
        bob = np.where((comm[:, self._bob] == 0).all(axis=1), 0.0, bob)
        eve = np.where((comm[:, self._eve] == 0).all(axis=1), 0.0, eve)
        rewards = np.repeat((eve - bob)[:, None], self.n_agents, axis=1)
        rewards[:, self._eve] = -eve
        return rewards

    def measure(self) -> dict[str, np.ndarray]:
        comm = self.world.comm
        return metrics.crypto_metrics(comm[:, self._bob], comm[:, self._eve], self._goal_colour(), self.goals[:, 0])


__all__ = [
    "SimpleAdversaryBatch",
    "SimpleCryptoBatch",
    "SimplePushBatch",
    "SimpleSpeakerListenerBatch",
    "SimpleSpreadBatch",
    "SimpleTagBatch",
]
