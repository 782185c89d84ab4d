"""Many particle worlds stepped together: mpe2's physics on ``(n_envs, n_entities, 2)`` arrays.

:class:`BatchedParticleWorld` holds ``n_envs`` worlds that share their entities' properties
(sizes, masses, which entities move and collide) and differ in their state. One :meth:`step`
of all of them is a fixed number of numpy calls, whatever the number of worlds and entities.

It reproduces ``mpe2._mpe_utils.core.World.step`` (MIT, Farama Foundation) operation by
operation, in float64, so that a world's state stays equal to mpe2's to rounding (bit for bit
on the tested scenarios):

- forces: the action force of each movable agent, then the soft contact force of every
  colliding pair ``(a, b)``, ``a < b``, in mpe2's loop order. The pair force is
  ``contact_force * (p_a - p_b) / d * k * logaddexp(0, -(d - s_a - s_b) / k)`` with
  ``d = sqrt(dx**2 + dy**2)``; ``a`` receives it and ``b`` its negative, where they move.
  Only pairs where both entities collide and one of them moves are computed (mpe2 evaluates
  the others and drops them). Each entity's forces are added up in mpe2's order (its action
  force, then its partners in ascending index), as a sequential numpy reduction. Two entities
  at the same position push each other with zero force (mpe2 divides by their zero distance
  and gets NaN);
- integration: ``p += v * dt`` (the old velocity), ``v = v * (1 - damping)``,
  ``v += (f / m) * dt``, then the speed is capped at ``max_speed``; immovable entities stay;
- communication: ``c = c_action + noise`` for agents that speak, zeros for silent ones.

Noise (``u_noise``, ``c_noise``) is drawn from this world's generator (mpe2 draws it from
numpy's global one); none of the MADDPG paper's scenarios has any.

This is the package's only particle physics: :class:`~sb3_maddpg.envs.particle.world.ParticleWorld`,
the one world of the drawing envs, is this batch with ``n_envs=1``. The world knows nothing about
rewards, observations or action spaces: scenarios own those (see :mod:`sb3_maddpg.envs.particle.actions`
for mpe2's action encoding).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_maddpg.envs.particle.actions import DEFAULT_SENSITIVITY

#: Distances below this count as this in the contact force's division: only coincident entities
#: (distance 0, where the direction ``p_a - p_b`` is 0 too) reach it, and their force is then exactly 0.
_MIN_DISTANCE = 1e-12
#: Pairs whose scaled gap -(d - d_min) / k is below this push with less than 1e-18 (softplus(-40) is 4e-18).
_FAR = -40.0
#: Up to this many pairs (in all worlds) one logaddexp over all of them is faster than one over the near ones.
_FEW_PAIRS = 256


def _per_entity(value: Any, n: int, name: str, dtype: type) -> np.ndarray:
    """A property of every entity (or agent): a scalar broadcast to ``(n,)``, or a copy of an ``(n,)`` array."""
    array = np.asarray(value, dtype=dtype)
    if array.ndim == 0:
        return np.full(n, array, dtype=dtype)
    if array.shape != (n,):
        raise ValueError(f"{name} must be a scalar or an array of shape ({n},), got shape {array.shape}.")
    return array.copy()


def _index_or_slice(mask: np.ndarray) -> slice | np.ndarray:
    """The entities where ``mask`` holds, as a slice when they are contiguous (a view, no copy)."""
    where = np.flatnonzero(mask)
    if where.size and where[-1] - where[0] + 1 == where.size:
        return slice(int(where[0]), int(where[-1]) + 1)
    return where


class BatchedParticleWorld:
    """The state of ``n_envs`` particle worlds with the same entities; see the module docstring.

    Entities ``0 .. n_agents - 1`` are the agents, the rest landmarks (mpe2's ``world.entities``).

    :param n_envs: number of worlds
    :param n_agents: agents per world
    :param n_landmarks: landmarks per world
    :param size: radius of each entity (scalar or ``(n_entities,)``)
    :param mass: mass of each entity
    :param movable: whether each entity moves (default: the agents)
    :param collide: whether each entity takes part in collisions
    :param max_speed: speed cap of each entity, ``inf`` for none
    :param dim_c: size of the communication channel
    :param silent: whether each agent's message is forced to zeros
    :param u_noise: standard deviation of each agent's action-force noise
    :param c_noise: standard deviation of each agent's message noise
    :param dt: time step
    :param damping: fraction of the velocity lost per step
    :param contact_force: stiffness of the contact response
    :param contact_margin: softness of the contact response
    :param rng: generator of the noise terms
    """

    dim_p = 2

    def __init__(
        self,
        n_envs: int,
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
        if int(n_envs) != n_envs or n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, got {n_envs!r}.")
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
        self.n_envs, self.n_agents, self.n_landmarks = int(n_envs), int(n_agents), int(n_landmarks)
        n = self.n_entities
        self.size = _per_entity(size, n, "size", float)
        self.mass = _per_entity(mass, n, "mass", float)
        self.movable = _per_entity(np.arange(n) < n_agents if movable is None else movable, n, "movable", bool)
        self.collide = _per_entity(collide, n, "collide", bool)
        self.max_speed = _per_entity(max_speed, n, "max_speed", float)
        if np.any(self.mass <= 0):
            raise ValueError("Every entity's mass must be positive.")
        if np.any(self.size < 0):
            raise ValueError("Entity sizes must be non-negative.")
        self.dim_c = int(dim_c)
        self.silent = _per_entity(silent, self.n_agents, "silent", bool)
        self.u_noise = _per_entity(u_noise, self.n_agents, "u_noise", float)
        self.c_noise = _per_entity(c_noise, self.n_agents, "c_noise", float)
        self.dt, self.damping = float(dt), float(damping)
        self.contact_force, self.contact_margin = float(contact_force), float(contact_margin)
        self.rng = rng if rng is not None else np.random.default_rng()
        self.pos = np.zeros((self.n_envs, n, self.dim_p))
        self.vel = np.zeros((self.n_envs, n, self.dim_p))
        self.comm = np.zeros((self.n_envs, self.n_agents, self.dim_c))
        #: The positions as complex numbers x + iy, a view of ``pos`` (which is only ever written in place):
        #: relative positions are one complex subtraction, much faster than on a trailing axis of 2.
        self.zpos = self.pos.view(np.complex128)[..., 0]
        self._build_contact_tables()
        self._moving = _index_or_slice(self.movable)
        self._any_moving = bool(self.movable.any())
        capped = self.movable & np.isfinite(self.max_speed)
        self._capped = _index_or_slice(capped) if capped.any() else None
        self._moving_are_agents = self.movable[: self.n_agents].all() and not self.movable[self.n_agents :].any()
        self._gather_moving = self._gather[:, self._moving]
        self._moving_mass = self.mass[self._moving, None]
        if self._n_pairs:
            self._table = np.zeros((self.n_envs, 2 * self._n_pairs + n + 1, self.dim_p))
        self._speaking = ~self.silent[:, None]
        self._all_silent = bool(self.silent.all())
        self._has_u_noise, self._has_c_noise = bool(np.any(self.u_noise)), bool(np.any(self.c_noise))

    @property
    def n_entities(self) -> int:
        return self.n_agents + self.n_landmarks

    def _build_contact_tables(self) -> None:
        """The colliding pairs, and for each entity the signed pair forces it receives, in mpe2's order.

        The forces a step adds up live in one array along its second axis: the pairs' forces
        (``+F``), their negatives (``-F``), the entities' action forces, then a zero. Entity
        ``i`` sums the columns ``self._gather[:, i]`` in order: its action force, then for
        each partner ``j`` ascending ``+F`` of pair ``(i, j)`` when ``i < j`` or ``-F`` of
        pair ``(j, i)`` when ``j < i``; short lists are padded with the zero.
        """
        n = self.n_entities
        pairs = [
            (a, b)
            for a in range(n)
            for b in range(a + 1, n)
            if self.collide[a] and self.collide[b] and (self.movable[a] or self.movable[b])
        ]
        self._pair_a = np.array([a for a, _ in pairs], dtype=np.intp)
        self._pair_b = np.array([b for _, b in pairs], dtype=np.intp)
        self._pair_ends = np.concatenate([self._pair_a, self._pair_b])
        n_pairs = len(pairs)
        self._n_pairs = n_pairs
        self._dist_min = (self.size[self._pair_a] + self.size[self._pair_b]) if n_pairs else np.zeros(0)
        zero_column = 2 * n_pairs + n
        index = {pair: p for p, pair in enumerate(pairs)}
        columns = []
        for i in range(n):
            column = [2 * n_pairs + i]
            for j in range(n):  # mpe2 adds each entity's contact forces in ascending partner order
                if j < i and (j, i) in index:
                    column.append(n_pairs + index[(j, i)])
                elif j > i and (i, j) in index:
                    column.append(index[(i, j)])
            columns.append(column)
        depth = max(len(c) for c in columns)
        self._gather = np.full((depth, n), zero_column, dtype=np.intp)
        for i, column in enumerate(columns):
            self._gather[: len(column), i] = column

    # -- stepping -------------------------------------------------------------------------
    def contact_forces(self, out: np.ndarray | None = None) -> np.ndarray:
        """The soft contact force of every colliding pair ``(a, b)`` on ``a``, ``(n_envs, n_pairs, 2)``.

        :param out: where to write them (default: a new array)
        """
        ends = np.take(self.zpos, self._pair_ends, axis=1)  # both ends of every pair, in one gather
        delta = ends[:, : self._n_pairs] - ends[:, self._n_pairs :]
        components = delta.view(np.float64).reshape(*delta.shape, 2)
        square = np.square(components)
        dist = np.sqrt(square[..., 0] + square[..., 1])
        k = self.contact_margin
        x = (self._dist_min - dist) / k  # -(d - d_min) / k, to the bit (IEEE subtraction is antisymmetric)
        # logaddexp(0, x) = log1p(exp(x)) is below 4e-18 once x < -40 (apart by more than 40 margins): a
        # force under 1e-18 that mpe2 adds and that no state of ours would show. numpy's logaddexp is slow
        # (and exp of such x runs into subnormals), so it runs on the near pairs only; the far ones add 0.
        if x.size <= _FEW_PAIRS:
            # Gathering the near pairs costs more than it saves here: the far ones go in at -inf (exactly 0).
            softplus = np.logaddexp(0, np.where(x > _FAR, x, -np.inf))
        else:
            softplus = np.zeros_like(x)
            near = np.flatnonzero(x > _FAR)
            if near.size:
                softplus.reshape(-1)[near] = np.logaddexp(0, x.reshape(-1)[near])
        penetration = softplus * k
        # The guard leaves every distance mpe2 divides by as it is, so the forces keep mpe2's bits.
        force = self.contact_force * components
        force /= np.maximum(dist, _MIN_DISTANCE)[..., None]
        return np.multiply(force, penetration[..., None], out=out)

    def step(self, u: np.ndarray, c: np.ndarray | None = None) -> None:
        """Advance every world by one time step.

        :param u: the agents' action forces ``(n_envs, n_agents, 2)``, already times their sensitivity
        :param c: the agents' messages ``(n_envs, n_agents, dim_c)`` (ignored for silent agents)
        """
        if self._has_u_noise:
            u = u + self.rng.standard_normal(u.shape) * self.u_noise[:, None]
        if self._any_moving:
            force = self._forces(u)
            moving = self._moving
            pos, vel = self.pos[:, moving], self.vel[:, moving]  # views when the movable entities are contiguous
            pos += vel * self.dt
            vel *= 1 - self.damping
            vel += (force / self._moving_mass) * self.dt
            if not isinstance(moving, slice):
                self.pos[:, moving], self.vel[:, moving] = pos, vel
            if self._capped is not None:
                self._cap_speed()
        if self.dim_c and not self._all_silent:
            self._communicate(c)

    def _forces(self, u: np.ndarray) -> np.ndarray:
        """The total force on each movable entity, ``(n_envs, n_movable, 2)``."""
        if self._n_pairs == 0:
            if self._moving_are_agents:
                return u
            full = np.zeros_like(self.pos)
            full[:, : self.n_agents] = u
            return full[:, self._moving]
        pairs, n_agents = self._n_pairs, self.n_agents
        # The forces to add up, in a table whose zero columns (landmarks' action forces, the padding) stay zero.
        table = self._table
        pair = self.contact_forces(out=table[:, :pairs])
        np.negative(pair, out=table[:, pairs : 2 * pairs])
        table[:, 2 * pairs : 2 * pairs + n_agents] = u
        # (n_envs, depth, n_movable, 2), reduced over depth: numpy adds the slices one after another,
        # so each entity's forces are summed in mpe2's order.
        return np.add.reduce(np.take(table, self._gather_moving, axis=1), axis=1)

    def _cap_speed(self) -> None:
        capped = self._capped
        vel = self.vel[:, capped]
        speed = np.sqrt(np.square(vel[..., 0]) + np.square(vel[..., 1]))
        max_speed = self.max_speed[capped]
        too_fast = speed > max_speed
        if too_fast.any():
            limited = vel / np.where(too_fast, speed, 1.0)[..., None] * max_speed[:, None]
            self.vel[:, capped] = np.where(too_fast[..., None], limited, vel)

    def _communicate(self, c: np.ndarray | None) -> None:
        if c is None:
            c = np.zeros_like(self.comm)
        if self._has_c_noise:
            c = c + self.rng.standard_normal(c.shape) * self.c_noise[:, None]
        self.comm = np.where(self._speaking, c, 0.0)

    # -- state ----------------------------------------------------------------------------
    def reset_state(self, worlds: slice | np.ndarray, pos: np.ndarray) -> None:
        """Start the given worlds at positions ``pos``, at rest and silent."""
        self.pos[worlds] = pos
        self.vel[worlds] = 0.0
        self.comm[worlds] = 0.0

    @classmethod
    def from_mpe(cls, mpe_world: Any, n_envs: int = 1, rng: np.random.Generator | None = None) -> BatchedParticleWorld:
        """``n_envs`` worlds with the properties of an mpe2 ``World`` (read by duck typing), each in its state."""
        entities = list(mpe_world.agents) + list(mpe_world.landmarks)
        agents = list(mpe_world.agents)
        if any(getattr(a, "action_callback", None) is not None for a in agents):
            raise ValueError("Scripted agents (action_callback) are not supported by the batched world.")
        world = cls(
            n_envs=n_envs,
            n_agents=len(agents),
            n_landmarks=len(mpe_world.landmarks),
            size=np.array([e.size for e in entities]),
            mass=np.array([e.mass for e in entities]),
            movable=np.array([e.movable for e in entities]),
            collide=np.array([e.collide for e in entities]),
            max_speed=np.array([np.inf if e.max_speed is None else e.max_speed for e in entities]),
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
        world.pos[:] = np.array([e.state.p_pos for e in entities], dtype=np.float64)
        world.vel[:] = np.array([e.state.p_vel for e in entities], dtype=np.float64)
        return world


def sensitivities(mpe_world: Any) -> np.ndarray:
    """Each agent's force multiplier: its ``accel``, mpe2's 5.0 when unset, ``(n_agents,)``."""
    return np.array([DEFAULT_SENSITIVITY if a.accel is None else a.accel for a in mpe_world.agents], dtype=np.float64)
