"""``n_envs`` rover worlds stepped together: one set of numpy calls per step for the whole batch.

The PettingZoo env pays a fixed cost of a few dozen small numpy calls and a few dicts per step,
whatever the world's size; stepping a batch of worlds in the same calls spreads that cost over
them. Each world is exactly the :class:`~sb3_maddpg.envs.rover.rover_domain_v0.RoverDomainEnv`
of the same keywords and seed: its episode starts come from that env's own ``start_positions``
(so the random streams are the same), and its steps go through the same :mod:`.world` and
:mod:`.sensors` code, with the worlds along a leading axis.

SB3 steps it through :class:`sb3_maddpg.common.vec_env.BatchedVecEnv`; this module itself
depends on numpy and gymnasium only.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_maddpg.envs.checks import check_finite_actions, limited_option
from sb3_maddpg.envs.joint_env import JointEnv
from sb3_maddpg.envs.rover import limits, world
from sb3_maddpg.envs.rover.rover_domain_v0 import RoverDomainEnv


class RoverDomainBatch:
    """A batch of rover worlds with joint arrays: observations ``(n_envs, n_rovers, obs_dim)``,
    actions ``(n_envs, n_rovers, 2)``, rewards ``(n_envs, n_rovers)``.

    Worlds are not reset automatically: :meth:`step` reports the truncations and the caller
    resets the worlds it wants with :meth:`reset`.

    :param n_envs: number of worlds
    :param env_kwargs: the keywords of :class:`~sb3_maddpg.envs.rover.rover_domain_v0.RoverDomainEnv`,
        the same for every world
    """

    def __init__(self, n_envs: int = 8, **env_kwargs: Any) -> None:
        why = f"each world is an env object of its own, all scored every step; {limits.__name__}.MAX_WORLDS"
        self.n_envs = limited_option("n_envs", n_envs, limits.MAX_WORLDS, why)
        #: One env per world: it draws the world's episode starts and renders it.
        self.worlds = [RoverDomainEnv(**env_kwargs) for _ in range(self.n_envs)]
        base = self.worlds[0]
        limits.check_counterfactual_size(base.n_rovers, base.n_pois, base.coupling, base.reward, self.n_envs)
        joint = JointEnv(base)
        self.agent_spec = joint.agent_spec
        self.observation_space, self.action_space = joint.observation_space, joint.action_space
        self.possible_agents = list(base.possible_agents)
        self.metadata, self.render_mode = dict(base.metadata), base.render_mode
        self.n_rovers, self.max_cycles, self.max_step = base.n_rovers, base.max_cycles, base.max_step
        self._world_size, self._sensors = base._world_size, base._sensors
        self._global = base.reward == "global"
        self._scores = world.EpisodeScores(
            base.n_rovers,
            base.poi_values,
            base.coupling,
            base.activation_distance,
            base.capture,
            base.min_distance,
            base.reward,
            base.reward_timing,
            lead=(self.n_envs,),
        )
        self._rover_positions = np.zeros((self.n_envs, base.n_rovers, 2))
        self._poi_positions = np.zeros((self.n_envs, base.n_pois, 2))
        self.poi_values = base.poi_values
        self._steps = np.zeros(self.n_envs, dtype=np.int64)
        self._no_terminations = np.zeros((self.n_envs, base.n_rovers), dtype=bool)

    def reset(
        self,
        seeds: Sequence[int | None] | None = None,
        options: Sequence[dict[str, Any] | None] | None = None,
        worlds: np.ndarray | None = None,
    ) -> np.ndarray:
        """Start a new episode in every world, or in the worlds where the boolean mask ``worlds`` is true.

        :param seeds: one seed (or ``None``) per world; world ``i`` then starts as
            ``RoverDomainEnv(...).reset(seed=seeds[i])`` does
        :param options: one ``reset`` options dict (or ``None``) per world
        :param worlds: ``(n_envs,)`` bool mask of the worlds to reset (default: all)
        :return: the observations of every world, ``(n_envs, n_rovers, obs_dim)`` float32
        """
        indices = range(self.n_envs) if worlds is None else np.flatnonzero(worlds)
        for i in indices:
            self._rover_positions[i], self._poi_positions[i] = self.worlds[i].start_positions(
                None if seeds is None else seeds[i], None if options is None else options[i]
            )
        self._steps[indices] = 0
        self._scores.reset(worlds)
        return self.observe()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Step every world once.

        :param actions: ``(n_envs, n_rovers, 2)`` moves in ``[-1, 1]`` (clipped)
        :return: observations ``(n_envs, n_rovers, obs_dim)`` float32; rewards ``(n_envs, n_rovers)``;
            terminations and truncations ``(n_envs, n_rovers)`` bool; metrics ``{"pois_observed",
            "global_reward"}``, each ``(n_envs,)``
        """
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != self._rover_positions.shape:
            raise ValueError(
                f"Expected actions of shape {self._rover_positions.shape} (n_envs, n_rovers, 2), got {actions.shape}."
            )
        check_finite_actions(actions, self.possible_agents, agent_axis=1)
        self._rover_positions = world.move_rovers(self._rover_positions, actions, self.max_step, self._world_size)
        self._steps += 1
        observations, distances = self._sensors.observe(self._rover_positions, self._poi_positions)
        last_step = self._steps >= self.max_cycles
        rewards = self._scores.update(distances, last_step)
        if self._global:
            rewards = np.repeat(rewards[:, None], self.n_rovers, axis=1)
        truncations = np.repeat(last_step[:, None], self.n_rovers, axis=1)
        return observations, rewards, self._no_terminations.copy(), truncations, self.metrics()

    def observe(self) -> np.ndarray:
        """Every world's observations of its current state, ``(n_envs, n_rovers, obs_dim)`` float32."""
        return self._sensors.observe(self._rover_positions, self._poi_positions)[0]

    def metrics(self) -> dict[str, np.ndarray]:
        """The task metrics of every world so far, ``(n_envs,)`` each (as in the env's ``info["metrics"]``)."""
        return {"pois_observed": self._scores.pois_observed.astype(np.float64), "global_reward": self._scores.team_g}

    def state(self) -> np.ndarray:
        """Every world's global state, ``(n_envs, state_dim)`` float32, laid out as the env's ``state()``."""
        return world.global_state(
            self._rover_positions, self._poi_positions, self.poi_values, self._scores.best_team[:, 0] > 0.0
        )

    def render(self, index: int = 0) -> np.ndarray | None:
        """Render world ``index`` (``render_mode="rgb_array"``), as its env would."""
        env = self.worlds[index]
        env._rover_positions = self._rover_positions[index].copy()
        env._scores.best_team[...] = self._scores.best_team[index]
        return env.render()

    def close(self) -> None:
        for env in self.worlds:
            env.close()
