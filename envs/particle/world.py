"""One particle world: the batch of one of :class:`~sb3_maddpg.envs.particle.batch.BatchedParticleWorld`.

The drawing envs step a single world with ``(n_entities, 2)`` arrays; the batched MPE steps
``n_envs`` worlds with ``(n_envs, n_entities, 2)`` arrays. Both go through the same physics
(the batch's, with ``n_envs=1`` here), so the two forms cannot drift apart; see
:mod:`sb3_maddpg.envs.particle.batch` for the equations.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_maddpg.envs.particle.batch import BatchedParticleWorld


def _shared(name: str) -> property:
    """A read-only property of the world, read from its batch (where the physics keeps it)."""
    return property(lambda self: getattr(self.batch, name), doc=f"The batch's ``{name}``.")


class ParticleWorld:
    """Positions, velocities and physical properties of agents and landmarks, stepped together.

    Entities ``0 .. n_agents - 1`` are the agents, the rest landmarks. Scalar properties are
    broadcast to every entity; pass arrays to set them per entity. The properties are fixed at
    construction (the batch builds its contact tables from them).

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

    dim_p = BatchedParticleWorld.dim_p

    n_agents = _shared("n_agents")
    n_landmarks = _shared("n_landmarks")
    n_entities = _shared("n_entities")
    size = _shared("size")
    mass = _shared("mass")
    movable = _shared("movable")
    collide = _shared("collide")
    max_speed = _shared("max_speed")
    dim_c = _shared("dim_c")
    silent = _shared("silent")
    u_noise = _shared("u_noise")
    c_noise = _shared("c_noise")
    dt = _shared("dt")
    damping = _shared("damping")
    contact_force = _shared("contact_force")
    contact_margin = _shared("contact_margin")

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
        self.batch = BatchedParticleWorld(
            n_envs=1,
            n_agents=n_agents,
            n_landmarks=n_landmarks,
            size=size,
            mass=mass,
            movable=movable,
            collide=collide,
            max_speed=max_speed,
            dim_c=dim_c,
            silent=silent,
            u_noise=u_noise,
            c_noise=c_noise,
            dt=dt,
            damping=damping,
            contact_force=contact_force,
            contact_margin=contact_margin,
            rng=rng,
        )

    @classmethod
    def of_batch(cls, batch: BatchedParticleWorld) -> ParticleWorld:
        """The world of a batch of one (``batch.n_envs == 1``), sharing its state."""
        if batch.n_envs != 1:
            raise ValueError(f"A ParticleWorld is a batch of one world, got n_envs={batch.n_envs}.")
        world = cls.__new__(cls)
        world.batch = batch
        return world

    @classmethod
    def from_mpe(cls, mpe_world: Any, rng: np.random.Generator | None = None) -> ParticleWorld:
        """A world with the properties and state of an ``mpe2`` ``World`` (read by duck typing).

        Scripted agents (``action_callback``) are not supported.
        """
        return cls.of_batch(BatchedParticleWorld.from_mpe(mpe_world, n_envs=1, rng=rng))

    # -- state: views of the batch's only world ---------------------------------------------
    @property
    def rng(self) -> np.random.Generator:
        """The generator of the noise terms."""
        return self.batch.rng

    @rng.setter
    def rng(self, rng: np.random.Generator) -> None:
        self.batch.rng = rng

    @property
    def pos(self) -> np.ndarray:
        """The positions ``(n_entities, 2)``, a view that the next :meth:`step` updates in place."""
        return self.batch.pos[0]

    @pos.setter
    def pos(self, pos: np.ndarray) -> None:
        # In place: the batch's complex view ``zpos`` must keep looking at the positions.
        self.batch.pos[0] = pos

    @property
    def vel(self) -> np.ndarray:
        """The velocities ``(n_entities, 2)``, a view that the next :meth:`step` updates in place."""
        return self.batch.vel[0]

    @vel.setter
    def vel(self, vel: np.ndarray) -> None:
        self.batch.vel[0] = vel

    @property
    def comm(self) -> np.ndarray:
        """The agents' messages ``(n_agents, dim_c)``."""
        return self.batch.comm[0]

    @property
    def agent_pos(self) -> np.ndarray:
        """A view of the agents' positions, ``(n_agents, 2)``."""
        return self.batch.pos[0, : self.n_agents]

    @property
    def agent_vel(self) -> np.ndarray:
        """A view of the agents' velocities, ``(n_agents, 2)``."""
        return self.batch.vel[0, : self.n_agents]

    # -- stepping -------------------------------------------------------------------------
    def step(self, u: np.ndarray, c: np.ndarray | None = None) -> None:
        """Advance the world by one time step.

        :param u: the agents' action forces, ``(n_agents, 2)`` (already scaled by the sensitivity)
        :param c: the agents' messages, ``(n_agents, dim_c)``; ignored for silent agents
        """
        u = np.asarray(u, dtype=np.float64)
        if u.shape != (self.n_agents, self.dim_p):
            raise ValueError(f"Expected action forces of shape {(self.n_agents, self.dim_p)}, got {u.shape}.")
        if c is not None:
            c = np.asarray(c, dtype=np.float64)
            if c.shape != (self.n_agents, self.dim_c):
                raise ValueError(f"Expected messages of shape {(self.n_agents, self.dim_c)}, got {c.shape}.")
            c = c[None]
        self.batch.step(u[None], c)

    # -- queries --------------------------------------------------------------------------
    def agent_distances(self) -> np.ndarray:
        """Pairwise distances between agents, ``(n_agents, n_agents)``."""
        z = self.batch.zpos[0, : self.n_agents]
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
