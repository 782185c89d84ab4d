"""The rover domain's world core: motion and the running episode scores, for one world or a batch.

Both the PettingZoo env (:mod:`.rover_domain_v0`, one world) and the vectorised env
(:mod:`.vector`, ``n_envs`` worlds in the same numpy calls) step through this module, so the two
forms cannot drift apart. Leading dimensions of every array index the worlds; with none the
arrays describe a single world.
"""

from __future__ import annotations

import numpy as np

from sb3_maddpg.envs.rover import rewards


def move_rovers(positions: np.ndarray, actions: np.ndarray, max_step: float, world_size: np.ndarray) -> np.ndarray:
    """New positions after one step: each action is clipped to ``[-1, 1]``, scaled, and the move clipped to the world.

    :param positions: ``(..., n_rovers, 2)``
    :param actions: ``(..., n_rovers, 2)``
    :param max_step: the longest move along each axis
    :param world_size: ``(2,)`` width and height
    :return: ``(..., n_rovers, 2)`` new positions (a new array)
    """
    # np.minimum/np.maximum: np.clip's Python wrapper costs several times more on tiny arrays.
    displacement = np.maximum(np.minimum(actions, 1.0), -1.0)
    if max_step != 1.0:
        displacement = displacement * max_step
    return np.minimum(np.maximum(positions + displacement, 0.0), world_size)


def global_state(
    rover_positions: np.ndarray, poi_positions: np.ndarray, poi_values: np.ndarray, observed: np.ndarray
) -> np.ndarray:
    """The global state: rover positions, POI positions (x, y interleaved), POI values, POI observed flags.

    :param rover_positions: ``(..., n_rovers, 2)``
    :param poi_positions: ``(..., n_pois, 2)``
    :param poi_values: ``(n_pois,)``
    :param observed: ``(..., n_pois)`` bool
    :return: ``(..., 2 * n_rovers + 4 * n_pois)`` float32
    """
    lead = observed.shape[:-1]
    if lead:
        rover_positions, poi_positions = rover_positions.reshape(*lead, -1), poi_positions.reshape(*lead, -1)
        poi_values = np.broadcast_to(poi_values, observed.shape)
    else:  # one world, every step: ravel and no broadcast keep it a third of the cost
        rover_positions, poi_positions = rover_positions.ravel(), poi_positions.ravel()
    return np.concatenate((rover_positions, poi_positions, poi_values, observed), axis=-1).astype(np.float32)


class EpisodeScores:
    """The best value so far of every POI, for the real team and the counterfactual teams, and the rewards they pay.

    :param n_rovers: number of rovers
    :param poi_values: ``(n_pois,)``
    :param coupling: rovers needed at once to observe a POI
    :param activation_distance: observation distance of a POI
    :param capture: one of :data:`~sb3_maddpg.envs.rover.rewards.CAPTURE_MODELS`
    :param min_distance: distances are clipped below at this value
    :param reward: one of :data:`~sb3_maddpg.envs.rover.rewards.REWARD_TYPES`
    :param reward_timing: ``"step"`` (each step pays ``R_t - R_{t-1}``) or ``"final"`` (the last step pays ``R_T``)
    :param lead: the batch shape of worlds, ``()`` for one world
    """

    def __init__(
        self,
        n_rovers: int,
        poi_values: np.ndarray,
        coupling: int,
        activation_distance: float,
        capture: str,
        min_distance: float,
        reward: str,
        reward_timing: str,
        lead: tuple[int, ...] = (),
    ) -> None:
        self.n_rovers, self.poi_values, self.coupling = n_rovers, poi_values, coupling
        self.activation_distance, self.capture, self.min_distance = activation_distance, capture, min_distance
        self.reward, self.reward_timing, self.lead = reward, reward_timing, lead
        self.removals = reward in ("difference", "dpp")
        self.additions = reward == "dpp"
        n_variants = 1 + (n_rovers if self.removals else 0) + (n_rovers * (coupling - 1) if self.additions else 0)
        n_pois = len(poi_values)
        #: ``(*lead, n_variants, n_pois)``: row 0 is the real team, the others the counterfactual teams.
        self.best_team = np.zeros((*lead, n_variants, n_pois))
        self.best_local = np.zeros((*lead, n_rovers, n_pois))
        # The global reward is one number per world, the others one per rover.
        self.episode_rewards = np.zeros(lead if reward == "global" else (*lead, n_rovers))
        #: The team's G so far, ``lead``-shaped (a float for one world).
        self.team_g: np.ndarray | float = np.zeros(lead)

    def reset(self, worlds: np.ndarray | None = None) -> None:
        """Clear the scores of every world, or of the worlds where the boolean mask ``worlds`` is true."""
        if worlds is None:
            self.best_team[...] = 0.0
            self.best_local[...] = 0.0
            self.episode_rewards = np.zeros_like(self.episode_rewards)
            self.team_g = np.zeros(self.lead)
        else:
            self.best_team[worlds] = 0.0
            self.best_local[worlds] = 0.0
            # The update rebinds episode_rewards (a scalar for one world's global reward): rebuild, don't assign.
            mask = worlds if self.reward == "global" else worlds[..., None]
            self.episode_rewards = np.where(mask, 0.0, self.episode_rewards)
            self.team_g = np.where(worlds, 0.0, self.team_g)

    @property
    def pois_observed(self) -> np.ndarray | int:
        """How many POIs the team has observed so far, ``lead``-shaped (best values are > 0 exactly for those)."""
        observed = self.best_team[..., 0, :]
        # count_nonzero with an axis costs several times more; one world needs none.
        return np.count_nonzero(observed, axis=-1) if self.lead else np.count_nonzero(observed)

    def update(self, distances: np.ndarray, last_step: np.ndarray | bool) -> np.ndarray:
        """Score one step's rover-to-POI distances; return the step's rewards.

        :param distances: ``(*lead, n_rovers, n_pois)``
        :param last_step: whether this is the episode's last step (``lead``-shaped, or one bool)
        :return: ``lead``-shaped for the global reward, else ``(*lead, n_rovers)``
        """
        if self.removals:
            teams = rewards.counterfactual_distances(distances, self.coupling, removals=True, additions=self.additions)
        else:
            teams = distances[..., None, :, :]
        values = rewards.poi_step_values(
            teams, self.poi_values, self.coupling, self.activation_distance, self.capture, self.min_distance
        )
        np.maximum(self.best_team, values, out=self.best_team)
        self.team_g = self.best_team[..., 0, :].sum(axis=-1)
        if self.reward == "global":
            episode_rewards = self.team_g
        elif self.reward == "local":
            local = rewards.local_step_values(
                distances, self.poi_values, self.activation_distance, self.capture, self.min_distance
            )
            np.maximum(self.best_local, local, out=self.best_local)
            episode_rewards = self.best_local.sum(axis=-1)
        else:
            totals = self.best_team.sum(axis=-1)
            episode_rewards = rewards.rewards_from_totals(totals, self.reward, self.n_rovers, self.coupling)
        if self.reward_timing == "final":
            if self.reward != "global":
                last_step = np.asarray(last_step)[..., None]
            return np.where(last_step, episode_rewards, 0.0)
        step_rewards = episode_rewards - self.episode_rewards
        self.episode_rewards = episode_rewards
        return step_rewards
