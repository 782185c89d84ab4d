"""What the two PressurePlate environments share: the PettingZoo plumbing around a :class:`PlateWorld`.

Subclasses build the world and say how to observe, reward and measure it; this class owns the
seeded random generator (move order and start cells), the action checks, the step counter and
time limit, rendering, and the PettingZoo dictionaries.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from sb3_maddpg.envs.checks import check_integer_actions, integer_option
from sb3_maddpg.envs.pressureplate.core import N_ACTIONS, PlateWorld
from sb3_maddpg.envs.pressureplate.rendering import render_world
from sb3_maddpg.envs.rendering import RENDER_MODES, human_window

_ORDER_BATCH = 256
_ACTION_NAMES = " (0-4: up, down, left, right, noop)"


class PlateEnvBase(ParallelEnv):
    """Shared base of the PressurePlate parallel envs (not an environment by itself).

    :param world: the grid core
    :param max_cycles: the time limit: episodes are truncated after this many steps (``None``: none)
    :param shuffle_starts: put the agents on a random permutation of the start cells at each reset
        (upstream's effective behaviour, made reproducible); ``False``: agent ``i`` on start cell ``i``
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (the frames in a window)
    :param global_state: expose ``state_space`` (so that :class:`~sb3_maddpg.envs.joint_env.JointEnv`
        passes :meth:`state` on in its infos); :meth:`state` itself always works
    """

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 10, "is_parallelizable": True}
    #: the metric whose last value is the episode's success (``info["is_success"]`` of the joint env)
    success_metric: str | None = "success"

    def __init__(
        self,
        world: PlateWorld,
        max_cycles: int | None,
        shuffle_starts: bool,
        render_mode: str | None,
        global_state: bool = False,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}."
            )
        if max_cycles is not None:
            max_cycles = integer_option("max_cycles", max_cycles, 1)
        self.world = world
        self.n_agents = world.n_agents
        self.max_cycles = max_cycles
        self.shuffle_starts = bool(shuffle_starts)
        self.render_mode = render_mode
        self._window = human_window(render_mode, self.metadata.get("name", ""), self.metadata["render_fps"])
        self.possible_agents = [f"agent_{i}" for i in range(self.n_agents)]
        self.agents: list[str] = []
        self.agent_name_mapping = {agent: i for i, agent in enumerate(self.possible_agents)}
        self.action_spaces = {agent: spaces.Discrete(N_ACTIONS) for agent in self.possible_agents}
        self._rng = np.random.default_rng()
        self._orders: list[list[int]] = []
        self.steps = 0
        self.last_order = list(range(self.n_agents))
        self._done = True
        if global_state:
            self.state_space = self._state_space()

    # -- spaces (each agent's space is one cached object) ----------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self.action_spaces[agent]

    # -- hooks for subclasses ------------------------------------------------------------------
    def _on_reset(self) -> None:
        """Reset the subclass's episode bookkeeping (after the world is reset)."""

    def _observe(self) -> np.ndarray:
        """``float32 (n_agents, obs_dim)``: every agent's observation."""
        raise NotImplementedError

    def _after_step(self) -> tuple[list[float], bool, dict[str, float]]:
        """After the world has moved: ``(per-agent rewards, terminated, metrics)``."""
        raise NotImplementedError

    def _metrics(self) -> dict[str, float]:
        """The metrics of the episode so far (used at reset)."""
        raise NotImplementedError

    # -- PettingZoo API ------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self._orders = []
        starts = self._rng.permutation(self.n_agents) if self.shuffle_starts else None
        self.world.reset(starts)
        self.steps = 0
        self._done = False
        self.agents = list(self.possible_agents)
        self._on_reset()
        obs = self._observe()
        metrics = self._metrics()
        infos = {agent: {"metrics": metrics} for agent in self.agents}
        if self._window is not None:
            self._window.show_new(self._render_frame)
        return dict(zip(self.agents, obs, strict=True)), infos

    def step(self, actions: dict[str, Any]):
        if self._done:
            raise RuntimeError("The episode has ended (or never started): call reset() before step().")
        self.world.step(self._action_list(actions), self._next_order())
        self.steps += 1
        rewards, terminated, metrics = self._after_step()
        truncated = not terminated and self.max_cycles is not None and self.steps >= self.max_cycles
        agents = self.agents
        obs = dict(zip(agents, self._observe(), strict=True))
        reward_dict = dict(zip(agents, rewards, strict=True))
        terminations = dict.fromkeys(agents, terminated)
        truncations = dict.fromkeys(agents, truncated)
        infos = {agent: {"metrics": metrics} for agent in agents}
        if terminated or truncated:
            self._done = True
            self.agents = []
        if self._window is not None:
            self._window.show_new(self._render_frame)
        return obs, reward_dict, terminations, truncations, infos

    def _next_order(self) -> list[int]:
        """This step's move order: a permutation from the seeded generator.

        Permutations are drawn 256 at a time (one numpy call instead of one per step); the stream
        is still a pure function of the seed.
        """
        if not self._orders:
            batch = np.tile(np.arange(self.n_agents), (_ORDER_BATCH, 1))
            self._orders = self._rng.permuted(batch, axis=1).tolist()
            self._orders.reverse()  # pop() from the end serves them in drawing order
        self.last_order = self._orders.pop()
        return self.last_order

    def _action_list(self, actions: dict[str, Any]) -> list[int]:
        try:
            acts = [actions[agent] for agent in self.possible_agents]
        except KeyError as err:
            missing = sorted(set(self.possible_agents) - set(actions))
            raise ValueError(f"step() needs an action for every agent; missing {missing}.") from err
        if all(type(act) is int for act in acts) and min(acts) >= 0 and max(acts) < N_ACTIONS:
            return acts  # the common case (JointEnv passes ints), without numpy's per-call cost
        try:
            array = np.asarray(acts).reshape(self.n_agents)
        except ValueError as err:
            raise ValueError(
                f"Actions must be integers 0-4 (up, down, left, right, noop), one per agent; got {actions}."
            ) from err
        # NaN, 2.7 or 7 name their agent here, before the world moves (int() used to truncate 2.7 silently).
        return check_integer_actions(array, self.possible_agents, N_ACTIONS, _ACTION_NAMES).tolist()

    def state(self) -> np.ndarray:
        """The global state: every agent's ``(x, y)``, then each door's open flag, then its countdown."""
        w = self.world
        xy = [v for c in w.cells for v in w.cell_xy[c]]
        return np.array(xy + w.door_open + w.door_timer, dtype=np.float32)

    def _state_space(self) -> spaces.Box:
        w = self.world
        high_xy = np.tile([w.width - 1, w.height - 1], self.n_agents)
        high_timer = w.hold_steps.max(axis=0, initial=0) if w.n_doors else np.zeros(0)
        high = np.concatenate([high_xy, np.ones(w.n_doors), high_timer]).astype(np.float32)
        return spaces.Box(np.zeros_like(high), high, dtype=np.float32)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() was called without a render_mode; pass render_mode='rgb_array'.")
            return None
        if self._window is not None:
            self._window.show(self._render_frame)
            return None
        return self._render_frame()

    def _render_frame(self) -> np.ndarray:
        return render_world(self.world)

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
