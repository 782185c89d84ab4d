"""The rover domain (Agogino and Tumer 2008): rovers that must observe POIs together, as a PettingZoo ParallelEnv.

``n_rovers`` rovers start near the centre of a ``width x height`` world; ``n_pois`` POIs are
placed at random away from the centre. Each step every rover moves by its action ``(dx, dy)``
(each in ``[-1, 1]``, times ``max_step``), clipped to the world. A POI is observed when at least
``coupling`` rovers are within ``activation_distance`` of it at once (tight coupling). The rover paper's
defaults: 30x30, 4 rovers, 10 POIs, coupling 2, activation distance 4, observation radius 20,
18 sectors (a 40-value observation), 50 steps, the global reward G handed out per step.

Sensors are in :mod:`sb3_maddpg.envs.rover.sensors`, rewards in :mod:`sb3_maddpg.envs.rover.rewards`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec

from sb3_maddpg.envs.checks import check_finite_actions, integer_option, number_option
from sb3_maddpg.envs.rendering import RENDER_MODES, human_window, render_size_option
from sb3_maddpg.envs.rover import limits, rewards, sensors, world

REWARD_TIMINGS = ("step", "final")
ROVER_SPAWNS = ("centre", "uniform")


class RoverDomainEnv(ParallelEnv):
    """The tightly coupled rover domain.

    :param n_rovers: number of rovers (agents ``rover_0`` .. ``rover_{n-1}``)
    :param n_pois: number of points of interest
    :param width: world width (x in ``[0, width]``)
    :param height: world height (y in ``[0, height]``)
    :param coupling: rovers needed within the activation distance at once to observe a POI
    :param activation_distance: how close (inclusive) a rover must be to observe a POI
    :param observation_radius: how far (inclusive) the sensors reach
    :param n_sectors: angular sectors per sensor; the observation has ``2 * n_sectors + 4`` values
    :param max_cycles: steps per episode (then every rover is truncated)
    :param max_step: a rover moves ``action * max_step`` per step (actions are clipped to ``[-1, 1]``)
    :param sensor_model: how a sector combines what it sees: ``"summed"``, ``"density"`` or ``"closest"``
    :param distance_power: a detection contributes ``weight / max(d, min_distance) ** distance_power``
    :param min_distance: distances are clipped below at this value, in the sensors and the rewards
    :param capture: ``"continuous"`` (``V / mean distance of the coupling closest rovers``) or ``"binary"``
        (``V / total value``)
    :param reward: ``"global"`` (G), ``"difference"`` (D), ``"dpp"`` (D++) or ``"local"``
    :param reward_timing: ``"step"``: each step pays the change of the episode reward (``R_t - R_{t-1}``),
        so off-policy learners see a reward every step; ``"final"``: the episode reward on the last step only
    :param poi_values: one value for every POI, or one per POI (all > 0)
    :param rover_spawn: ``"centre"``: rovers start uniformly within ``rover_spawn_radius`` of the centre (the
        paper's training setting); ``"uniform"``: anywhere in the world (the paper's autoencoder data)
    :param rover_spawn_radius: radius of the ``"centre"`` start disk
    :param poi_min_center_distance: POIs are placed uniformly in the world at least this far from the centre
    :param rover_positions: fixed ``(n_rovers, 2)`` start positions instead of random ones
    :param poi_positions: fixed ``(n_pois, 2)`` POI positions instead of random ones
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (the frames in a window)
    :param render_size: side of the rendered image in pixels

    ``reset(options=...)`` also accepts ``"rover_positions"`` and ``"poi_positions"`` for one episode.
    """

    metadata = {
        "name": "rover_domain_v0",
        "render_modes": ["rgb_array", "human"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        n_rovers: int = 4,
        n_pois: int = 10,
        width: float = 30.0,
        height: float = 30.0,
        coupling: int = 2,
        activation_distance: float = 4.0,
        observation_radius: float = 20.0,
        n_sectors: int = 18,
        max_cycles: int = 50,
        max_step: float = 1.0,
        sensor_model: str = "summed",
        distance_power: float = 2.0,
        min_distance: float = 1.0,
        capture: str = "continuous",
        reward: str = "global",
        reward_timing: str = "step",
        poi_values: float | Sequence[float] = 1.0,
        rover_spawn: str = "centre",
        rover_spawn_radius: float = 1.0,
        poi_min_center_distance: float = 6.0,
        rover_positions: Sequence[Sequence[float]] | np.ndarray | None = None,
        poi_positions: Sequence[Sequence[float]] | np.ndarray | None = None,
        render_mode: str | None = None,
        render_size: int = 400,
    ) -> None:
        _check_choice("sensor_model", sensor_model, sensors.SENSOR_MODELS)
        _check_choice("capture", capture, rewards.CAPTURE_MODELS)
        _check_choice("reward", reward, rewards.REWARD_TYPES)
        _check_choice("reward_timing", reward_timing, REWARD_TIMINGS)
        _check_choice("rover_spawn", rover_spawn, ROVER_SPAWNS)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}.")
        limits.check_counts(n_rovers, n_pois, n_sectors)
        render_size_option(render_size)
        integer_option("coupling", coupling)
        if not 1 <= coupling <= n_rovers:
            raise ValueError(
                f"coupling must be an integer in [1, n_rovers={n_rovers}], got {coupling!r}: "
                "with more rovers needed than exist no POI can ever be observed."
            )
        limits.check_counterfactual_size(int(n_rovers), int(n_pois), int(coupling), reward)
        integer_option("max_cycles", max_cycles, 1)
        # A negative power makes a detection grow with distance (and 1 / inf ** -p divides by 0).
        number_option("distance_power", distance_power, 0.0)
        for name, value in (
            ("width", width),
            ("height", height),
            ("activation_distance", activation_distance),
            ("observation_radius", observation_radius),
            ("max_step", max_step),
            ("min_distance", min_distance),
        ):
            number_option(name, value, 0.0, strictly=True)
        number_option("rover_spawn_radius", rover_spawn_radius, 0.0)
        number_option("poi_min_center_distance", poi_min_center_distance, 0.0)
        if poi_min_center_distance >= 0.5 * min(width, height):
            raise ValueError(
                f"poi_min_center_distance={poi_min_center_distance} leaves too little room for random POIs in a "
                f"{width}x{height} world: use a value below half the smaller side ({0.5 * min(width, height)})."
            )

        self.n_rovers, self.n_pois, self.n_sectors = int(n_rovers), int(n_pois), int(n_sectors)
        self.width, self.height = float(width), float(height)
        self.coupling = int(coupling)
        self.activation_distance, self.observation_radius = float(activation_distance), float(observation_radius)
        self.max_cycles, self.max_step = int(max_cycles), float(max_step)
        self.sensor_model, self.distance_power, self.min_distance = (
            sensor_model,
            float(distance_power),
            float(min_distance),
        )
        self.capture, self.reward, self.reward_timing = capture, reward, reward_timing
        self.rover_spawn, self.rover_spawn_radius = rover_spawn, float(rover_spawn_radius)
        self.poi_min_center_distance = float(poi_min_center_distance)
        self.poi_values = self._parse_values(poi_values)
        self._world_size = np.array([self.width, self.height])
        self.fixed_rover_positions = self._parse_positions(rover_positions, self.n_rovers, "rover_positions")
        self.fixed_poi_positions = self._parse_positions(poi_positions, self.n_pois, "poi_positions")
        self.render_mode, self.render_size = render_mode, int(render_size)
        self._window = human_window(render_mode, self.metadata["name"], self.metadata["render_fps"])

        self.possible_agents = [f"rover_{i}" for i in range(self.n_rovers)]
        self.agents: list[str] = []
        # One space object per agent (each seeds and samples on its own), the same one on every call.
        self.observation_spaces = {agent: self._build_observation_space() for agent in self.possible_agents}
        self.action_spaces = {
            agent: spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32) for agent in self.possible_agents
        }
        self.state_space = self._build_state_space()
        self._sensors = sensors.SectorSensors(
            self.n_rovers,
            self.poi_values,
            self.width,
            self.height,
            self.n_sectors,
            self.observation_radius,
            self.sensor_model,
            self.min_distance,
            self.distance_power,
        )
        self._rng = np.random.default_rng()
        self._rover_positions = np.zeros((self.n_rovers, 2))
        self._poi_positions = np.zeros((self.n_pois, 2))
        self._steps = 0
        self._scores = world.EpisodeScores(
            self.n_rovers,
            self.poi_values,
            self.coupling,
            self.activation_distance,
            self.capture,
            self.min_distance,
            self.reward,
            self.reward_timing,
        )

    # -- spaces -----------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    def _build_observation_space(self) -> spaces.Box:
        scale = 1.0 / self.min_distance**self.distance_power
        if self.sensor_model == "summed":
            rover_high, poi_high = (self.n_rovers - 1) * scale, float(self.poi_values.sum()) * scale
        else:
            rover_high, poi_high = scale, float(self.poi_values.max()) * scale
        # A little slack: the float32 cast of a sum can round up past the exact bound.
        slack = 1.0 + 1e-5
        walls_x, walls_y = min(self.width, self.observation_radius), min(self.height, self.observation_radius)
        high = np.concatenate(
            (
                np.full(self.n_sectors, rover_high * slack),
                np.full(self.n_sectors, poi_high * slack),
                [walls_x, walls_y, walls_x, walls_y],
            )
        ).astype(np.float32)
        low = np.concatenate((np.zeros(2 * self.n_sectors), np.full(4, -1.0))).astype(np.float32)
        return spaces.Box(low, high, dtype=np.float32)

    def _build_state_space(self) -> spaces.Box:
        """Rover positions, POI positions (x, y interleaved), POI values, POI observed flags (0/1)."""
        world = np.array([self.width, self.height])
        high = np.concatenate(
            (
                np.tile(world, self.n_rovers),
                np.tile(world, self.n_pois),
                np.full(self.n_pois, self.poi_values.max()),
                np.ones(self.n_pois),
            )
        ).astype(np.float32)
        return spaces.Box(np.zeros_like(high), high, dtype=np.float32)

    # -- input parsing ----------------------------------------------------------------------
    def _parse_values(self, poi_values: float | Sequence[float]) -> np.ndarray:
        values = np.asarray(poi_values, dtype=np.float64)
        if values.ndim == 0:
            values = np.full(self.n_pois, float(values))
        if values.shape != (self.n_pois,):
            raise ValueError(
                f"poi_values must be one number or {self.n_pois} numbers (one per POI), got {values.shape}."
            )
        if not (np.isfinite(values).all() and (values > 0).all()):
            raise ValueError(f"poi_values must be finite and > 0, got {values}.")
        return values

    def _parse_positions(self, positions: Any, count: int, name: str) -> np.ndarray | None:
        if positions is None:
            return None
        array = np.asarray(positions, dtype=np.float64)
        if array.shape != (count, 2):
            raise ValueError(f"{name} must have shape ({count}, 2), got {array.shape}.")
        inside = (array >= 0).all() and (array <= self._world_size).all()
        if not (np.isfinite(array).all() and inside):
            raise ValueError(f"{name} must lie inside the world [0, {self.width}] x [0, {self.height}].")
        return array.copy()

    # -- placement --------------------------------------------------------------------------
    def _spawn_rovers(self) -> np.ndarray:
        if self.rover_spawn == "uniform":
            return self._rng.random((self.n_rovers, 2)) * self._world_size
        # Uniform in a disk: the sqrt keeps the density even from the centre out.
        radius = self.rover_spawn_radius * np.sqrt(self._rng.random(self.n_rovers))
        angle = self._rng.uniform(0.0, 2.0 * np.pi, self.n_rovers)
        centre = self._world_size / 2.0
        positions = centre + np.stack((radius * np.cos(angle), radius * np.sin(angle)), axis=1)
        return np.clip(positions, 0.0, self._world_size)

    def _place_pois(self) -> np.ndarray:
        centre = self._world_size / 2.0
        accepted = np.empty((0, 2))
        for _ in range(1000):
            candidates = self._rng.random((2 * self.n_pois, 2)) * self._world_size
            far = np.linalg.norm(candidates - centre, axis=1) >= self.poi_min_center_distance
            accepted = np.concatenate((accepted, candidates[far]))
            if len(accepted) >= self.n_pois:
                return accepted[: self.n_pois]
        raise RuntimeError("Could not place the POIs: lower poi_min_center_distance.")

    # -- PettingZoo API -----------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        self._rover_positions, self._poi_positions = self.start_positions(seed, options)
        self.agents = list(self.possible_agents)
        self._steps = 0
        self._scores.reset()
        observations, _ = self._observe()
        infos = {agent: {"metrics": self._metrics()} for agent in self.agents}
        if self._window is not None:
            self._window.show_new(self._rgb_frame)
        return observations, infos

    def start_positions(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Draw an episode's rover and POI positions, as :meth:`reset` does (reseeding first when ``seed`` is given).

        :return: ``(n_rovers, 2)`` and ``(n_pois, 2)`` new arrays
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = options or {}
        rover_positions = self._parse_positions(options.get("rover_positions"), self.n_rovers, "rover_positions")
        poi_positions = self._parse_positions(options.get("poi_positions"), self.n_pois, "poi_positions")
        # Draw both every episode so that fixing one layout leaves the other's random stream unchanged.
        spawned, placed = self._spawn_rovers(), self._place_pois()
        if rover_positions is None:
            rover_positions = self.fixed_rover_positions if self.fixed_rover_positions is not None else spawned
        if poi_positions is None:
            poi_positions = self.fixed_poi_positions if self.fixed_poi_positions is not None else placed
        return rover_positions.copy(), poi_positions.copy()

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("The episode is over (or never started): call reset() before step().")
        self._move(self._stack_actions(actions))
        self._steps += 1
        observations, distances = self._observe()
        step_rewards = self._score(distances)
        truncated = self._steps >= self.max_cycles
        agents = self.agents
        if isinstance(step_rewards, float):  # the global reward: one number for the whole team
            reward_dict = dict.fromkeys(agents, step_rewards)
        else:
            reward_dict = dict(zip(agents, step_rewards.tolist(), strict=True))
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, truncated)
        metrics = self._metrics()
        infos = {agent: {"metrics": dict(metrics)} for agent in agents}
        if truncated:
            self.agents = []
        if self._window is not None:
            self._window.show_new(self._rgb_frame)
        return observations, reward_dict, terminations, truncations, infos

    def _stack_actions(self, actions: dict[str, Any]) -> np.ndarray:
        try:
            stacked = np.array([actions[agent] for agent in self.agents], dtype=np.float64)
        except KeyError as missing:
            raise KeyError(
                f"No action for {missing}: step() needs one (dx, dy) action per rover in env.agents."
            ) from None
        if stacked.shape != (self.n_rovers, 2):
            raise ValueError(f"Each rover's action is (dx, dy), shape (2,); got actions of shape {stacked.shape[1:]}.")
        check_finite_actions(stacked, self.agents)
        return stacked

    def _move(self, actions: np.ndarray) -> None:
        self._rover_positions = world.move_rovers(self._rover_positions, actions, self.max_step, self._world_size)

    def _score(self, distances: np.ndarray) -> np.ndarray | float:
        """Update the best POI values with this step's rover-to-POI distances; return this step's rewards.

        The global reward returns one float (the same for every rover), the others one value per rover.
        """
        step_rewards = self._scores.update(distances, self._steps >= self.max_cycles)
        return float(step_rewards) if self.reward == "global" else step_rewards

    def _observe(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        observations, poi_distances = self._sensors.observe(self._rover_positions, self._poi_positions)
        # A comprehension: dict(zip(..., strict=True)) over array rows costs twice as much.
        return {agent: observations[i] for i, agent in enumerate(self.possible_agents)}, poi_distances

    def _metrics(self) -> dict[str, float]:
        return {"pois_observed": float(self._scores.pois_observed), "global_reward": float(self._scores.team_g)}

    def state(self) -> np.ndarray:
        """The global state: see :meth:`_build_state_space` for its layout."""
        return world.global_state(
            self._rover_positions, self._poi_positions, self.poi_values, self._scores.best_team[0] > 0.0
        )

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        if self._window is not None:
            self._window.show(self._rgb_frame)
            return None
        return self._rgb_frame()

    def _rgb_frame(self) -> np.ndarray:
        from sb3_maddpg.envs.rover.rendering import draw_world

        return draw_world(
            self._rover_positions,
            self._poi_positions,
            self._scores.best_team[0] > 0.0,
            self.width,
            self.height,
            self.activation_distance,
            self.render_size,
        )

    def close(self) -> None:
        if self._window is not None:
            self._window.close()


def _check_choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}.")


def parallel_env(**kwargs: Any) -> RoverDomainEnv:
    """The rover domain as a PettingZoo ``ParallelEnv`` (keywords: see :class:`RoverDomainEnv`)."""
    return RoverDomainEnv(**kwargs)


#: The env class itself, as in the package's other families.
raw_env = RoverDomainEnv


def batched_env(n_envs: int = 8, **kwargs: Any):
    """``n_envs`` worlds stepped in the same numpy calls (see :class:`~sb3_maddpg.envs.rover.batch.RoverDomainBatch`);
    SB3 steps it through :class:`sb3_maddpg.common.vec_env.BatchedVecEnv`."""
    from sb3_maddpg.envs.rover.batch import RoverDomainBatch

    return RoverDomainBatch(n_envs, **kwargs)


def env(**kwargs: Any):
    """The rover domain as a PettingZoo AEC env (converted from the parallel env)."""
    return parallel_to_aec(parallel_env(**kwargs))
