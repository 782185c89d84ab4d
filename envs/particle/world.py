"""A numpy-vectorised particle world with the equations of motion of the multi-agent particle envs.

It reproduces ``mpe2._mpe_utils.core.World.step`` (MIT, Farama Foundation; originally OpenAI's
multiagent-particle-envs) with every entity held in arrays, so one step costs a fixed number
of numpy calls whatever the number of agents, instead of mpe2's Python loop over all pairs.

Per step, for every movable entity ``i`` (agents first, then landmarks, as in mpe2):

- force: ``f_i = u_i + noise_i + sum_{j != i} c * (p_i - p_j) / d_ij * k * softplus(-(d_ij - s_i - s_j) / k)``
  with ``d_ij = |p_i - p_j|``, where ``u_i`` is the action force, ``c = contact_force``,
  ``k = contact_margin``, ``s`` the sizes, and the sum runs over the entities that collide;
- integration: ``p_i += v_i * dt`` (with the *old* velocity), ``v_i = v_i * (1 - damping) + f_i / m_i * dt``,
  then the speed is capped at ``max_speed``;
- communication: ``c_i = c_action_i + noise`` for agents that are not silent, else zeros.

The world knows nothing about rewards, observations or actions spaces: scenarios own those
(see :mod:`sb3_maddpg.envs.particle.actions` for mpe2's action encoding).
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Distances below this count as this in the contact force's division (only zero separations reach it).
_MIN_DISTANCE = 1e-12


def _to_complex(points: np.ndarray) -> np.ndarray:
    """``(n, 2)`` float64 points as ``(n,)`` complex ``x + iy`` (a view when the array is contiguous)."""
    return np.ascontiguousarray(points, dtype=np.float64).view(np.complex128)[:, 0]


class ParticleWorld:
    """Positions, velocities and physical properties of agents and landmarks, stepped together.

    Entities ``0 .. n_agents - 1`` are the agents, the rest landmarks. Scalar properties are
    broadcast to every entity; pass arrays to set them per entity.

    :param n_agents: number of agents (entities that take actions)
    :param n_landmarks: number of landmarks
    :param size: radius of each entity (mpe2's default 0.05)
    :param mass: mass of each entity
    :param movable: whether each entity moves (agents by default, landmarks not)
    :param collide: whether each entity takes part in collisions
    :param max_speed: speed cap of each entity; ``inf`` (default) for none
    :param dim_c: size of the communication channel
    :param silent: whether each agent's communication is forced to zeros (default all silent)
    :param u_noise: standard deviation of the Gaussian noise added to each agent's action force
    :param c_noise: standard deviation of the Gaussian noise added to each agent's message
    :param dt: simulation time step
    :param damping: fraction of the velocity lost each step
    :param contact_force: stiffness of the collision response
    :param contact_margin: softness of the collision response
    :param rng: the generator for the noise terms (only drawn from when a noise is non-zero)
    """

    dim_p = 2

    def __init__(
        self,
        n_agents: int,
        n_landmarks: int = 0,
        size: float | np.ndarray = 0.05,
        mass: float | np.ndarray = 1.0,
        movable: bool | np.ndarray | None = None,
        collide: bool | np.ndarray = True,
        max_speed: float | np.ndarray = np.inf,
        dim_c: int = 0,
        silent: bool | np.ndarray = True,
        u_noise: float | np.ndarray = 0.0,
        c_noise: float | np.ndarray = 0.0,
        dt: float = 0.1,
        damping: float = 0.25,
        contact_force: float = 1e2,
        contact_margin: float = 1e-3,
        rng: np.random.Generator | None = None,
    ) -> None:
        if n_agents < 0 or n_landmarks < 0 or n_agents + n_landmarks == 0:
            raise ValueError(f"A world needs at least one entity, got {n_agents} agents and {n_landmarks} landmarks.")
        if dt <= 0:
            raise ValueError(f"dt must be positive, got {dt}.")
        if not 0.0 <= damping <= 1.0:
            raise ValueError(
                f"damping is a fraction of the velocity lost per step: it must be in [0, 1], got {damping}."
            )
        if contact_margin <= 0:
            raise ValueError(f"contact_margin must be positive, got {contact_margin}.")
        self.n_agents = int(n_agents)
        self.n_landmarks = int(n_landmarks)
        n = self.n_entities
        if movable is None:
            movable = np.arange(n) < self.n_agents
        self.size = self._per_entity(size, n, "size", float)
        self.mass = self._per_entity(mass, n, "mass", float)
        self.movable = self._per_entity(movable, n, "movable", bool)
        self.collide = self._per_entity(collide, n, "collide", bool)
        self.max_speed = self._per_entity(max_speed, n, "max_speed", float)
        if np.any(self.mass <= 0):
            raise ValueError("Every entity's mass must be positive.")
        if np.any(self.size < 0):
            raise ValueError("Entity sizes must be non-negative.")
        self.dim_c = int(dim_c)
        self.silent = self._per_entity(silent, self.n_agents, "silent", bool)
        self.u_noise = self._per_entity(u_noise, self.n_agents, "u_noise", float)
        self.c_noise = self._per_entity(c_noise, self.n_agents, "c_noise", float)
        self.dt = float(dt)
        self.damping = float(damping)
        self.contact_force = float(contact_force)
        self.contact_margin = float(contact_margin)
        self.rng = rng if rng is not None else np.random.default_rng()
        self.pos = np.zeros((n, self.dim_p), dtype=np.float64)
        self.vel = np.zeros((n, self.dim_p), dtype=np.float64)
        self.comm = np.zeros((self.n_agents, self.dim_c), dtype=np.float64)
        self.refresh_properties()

    @property
    def n_entities(self) -> int:
        return self.n_agents + self.n_landmarks

    @property
    def agent_pos(self) -> np.ndarray:
        """A view of the agents' positions, ``(n_agents, 2)``."""
        return self.pos[: self.n_agents]

    @property
    def agent_vel(self) -> np.ndarray:
        """A view of the agents' velocities, ``(n_agents, 2)``."""
        return self.vel[: self.n_agents]

    @staticmethod
    def _per_entity(value: Any, n: int, name: str, dtype: type) -> np.ndarray:
        array = np.asarray(value, dtype=dtype)
        if array.ndim == 0:
            return np.full(n, array, dtype=dtype)
        if array.shape != (n,):
            raise ValueError(f"{name} must be a scalar or an array of shape ({n},), got shape {array.shape}.")
        return array.copy()

    def refresh_properties(self) -> None:
        """Recompute the cached index sets; call after changing ``size``, ``movable``, ``collide`` or ``max_speed``."""
        self._colliders = np.flatnonzero(self.collide)
        self._all_collide = len(self._colliders) == self.n_entities
        self._collider_sizes = self.size[self._colliders]
        self._dist_min = self._collider_sizes[:, None] + self._collider_sizes[None, :]
        self._all_movable = bool(self.movable.all())
        self._any_speed_cap = bool(np.isfinite(self.max_speed).any())
        self._movable_mask = self.movable[:, None]

    # -- forces ---------------------------------------------------------------------------
    def collision_forces(self) -> np.ndarray:
        """The soft contact force on every entity from every other colliding entity, ``(n_entities, 2)``.

        mpe2 evaluates the softplus penetration for every colliding pair, touching or not (the
        force is then tiny but not zero): we do the same so that positions match to rounding.
        Positions are handled as complex numbers ``x + iy``, which halves the numpy calls.
        """
        idx = self._colliders
        if idx.size < 2:
            return np.zeros_like(self.pos)
        p = self.pos if self._all_collide else self.pos[idx]
        z = _to_complex(p)
        delta = z[:, None] - z[None, :]  # delta[i, j] = p_i - p_j
        dist = np.abs(delta)
        k = self.contact_margin
        penetration = np.logaddexp(0, (self._dist_min - dist) / k) * k
        # Guard the division: the diagonal (and coincident entities, where mpe2 gives NaN) have
        # delta = 0, so their force is exactly zero.
        pair_force = delta * (self.contact_force * penetration / np.maximum(dist, _MIN_DISTANCE))
        total = pair_force.sum(axis=1)
        if self._all_collide:
            return total.view(np.float64).reshape(-1, 2)
        forces = np.zeros_like(self.pos)
        forces[idx, 0] = total.real
        forces[idx, 1] = total.imag
        return forces

    def _action_noise(self, scale: np.ndarray, shape: tuple[int, ...]) -> np.ndarray | float:
        if not np.any(scale):
            return 0.0
        return self.rng.standard_normal(shape) * scale[:, None]

    # -- stepping -------------------------------------------------------------------------
    def step(self, u: np.ndarray, c: np.ndarray | None = None) -> None:
        """Advance the world by one time step.

        :param u: the agents' action forces, ``(n_agents, 2)`` (already scaled by the sensitivity)
        :param c: the agents' messages, ``(n_agents, dim_c)``; ignored for silent agents
        """
        u = np.asarray(u, dtype=np.float64)
        if u.shape != (self.n_agents, self.dim_p):
            raise ValueError(f"Expected action forces of shape {(self.n_agents, self.dim_p)}, got {u.shape}.")
        force = self.collision_forces()
        action_force = u + self._action_noise(self.u_noise, u.shape)
        force[: self.n_agents] += np.where(self.movable[: self.n_agents, None], action_force, 0.0)
        self._integrate(force)
        self._update_comm(c)

    def _integrate(self, force: np.ndarray) -> None:
        new_pos = self.pos + self.vel * self.dt
        new_vel = self.vel * (1 - self.damping)
        new_vel += (force / self.mass[:, None]) * self.dt
        if self._any_speed_cap:
            speed = np.sqrt(np.square(new_vel[:, 0]) + np.square(new_vel[:, 1]))
            too_fast = speed > self.max_speed
            if too_fast.any():
                capped = new_vel / np.where(too_fast, speed, 1.0)[:, None] * self.max_speed[:, None]
                new_vel = np.where(too_fast[:, None], capped, new_vel)
        if self._all_movable:
            self.pos, self.vel = new_pos, new_vel
        else:
            self.pos = np.where(self._movable_mask, new_pos, self.pos)
            self.vel = np.where(self._movable_mask, new_vel, self.vel)

    def _update_comm(self, c: np.ndarray | None) -> None:
        if self.dim_c == 0:
            return
        if c is None:
            c = np.zeros((self.n_agents, self.dim_c))
        c = np.asarray(c, dtype=np.float64)
        if c.shape != (self.n_agents, self.dim_c):
            raise ValueError(f"Expected messages of shape {(self.n_agents, self.dim_c)}, got {c.shape}.")
        self.comm = np.where(self.silent[:, None], 0.0, c + self._action_noise(self.c_noise, c.shape))

    # -- queries --------------------------------------------------------------------------
    def agent_distances(self) -> np.ndarray:
        """Pairwise distances between agents, ``(n_agents, n_agents)``."""
        z = _to_complex(self.agent_pos)
        return np.abs(z[:, None] - z[None, :])

    def agent_collisions(self, distances: np.ndarray | None = None) -> np.ndarray:
        """Which pairs of distinct agents overlap (``dist < size_i + size_j``, mpe2's ``is_collision``).

        :param distances: the agents' pairwise distances, if already computed
        :return: a symmetric boolean ``(n_agents, n_agents)`` matrix with a false diagonal
        """
        if distances is None:
            distances = self.agent_distances()
        s = self.size[: self.n_agents]
        touching = distances < s[:, None] + s[None, :]
        np.fill_diagonal(touching, False)
        return touching

    # -- interoperability with mpe2 -------------------------------------------------------
    @classmethod
    def from_mpe(cls, mpe_world: Any, rng: np.random.Generator | None = None) -> ParticleWorld:
        """Build a world with the properties and state of an ``mpe2`` ``World`` (read by duck typing).

        Scripted agents (``action_callback``) are not supported: step them yourself.
        """
        entities = list(mpe_world.agents) + list(mpe_world.landmarks)
        agents = list(mpe_world.agents)

        def speed(e: Any) -> float:
            return np.inf if e.max_speed is None else float(e.max_speed)

        world = cls(
            n_agents=len(agents),
            n_landmarks=len(mpe_world.landmarks),
            size=np.array([e.size for e in entities]),
            mass=np.array([e.mass for e in entities]),
            movable=np.array([e.movable for e in entities]),
            collide=np.array([e.collide for e in entities]),
            max_speed=np.array([speed(e) for e in entities]),
            dim_c=mpe_world.dim_c,
            silent=np.array([a.silent for a in agents]),
            u_noise=np.array([a.u_noise or 0.0 for a in agents]),
            c_noise=np.array([a.c_noise or 0.0 for a in agents]),
            dt=mpe_world.dt,
            damping=mpe_world.damping,
            contact_force=mpe_world.contact_force,
            contact_margin=mpe_world.contact_margin,
            rng=rng,
        )
        world.pos = np.array([e.state.p_pos for e in entities], dtype=np.float64)
        world.vel = np.array([e.state.p_vel for e in entities], dtype=np.float64)
        return world
