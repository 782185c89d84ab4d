"""The rovers' sensors: pure numpy functions of positions, no state.

Each rover sees the world through ``n_sectors`` equal angular sectors centred on itself
(angles counter-clockwise from the +x axis, in ``[0, 360)``). Per sector it senses two
channels, the other rovers and the POIs, and it also senses its distance to the four walls.
The observation is ``[rover sectors (n_sectors), POI sectors (n_sectors), walls (4)]``, the
rover paper's layout (40 values with 18 sectors).

A detected object contributes ``weight / max(d, min_distance) ** distance_power`` (weight 1
for a rover, the POI's value for a POI), and the sector's reading combines the contributions
of the objects within the observation radius (``d <= observation_radius``) by one of the
:data:`SENSOR_MODELS`:

- ``"summed"``: their sum (the rover paper's sensor);
- ``"density"``: their mean (0 for an empty sector);
- ``"closest"``: the contribution of the closest one.
"""

from __future__ import annotations

import math

import numpy as np

SENSOR_MODELS = ("summed", "density", "closest")

#: A point this close (in sector widths) below a boundary belongs to the next sector, so that an
#: angle such as ``atan2(sin 20deg, cos 20deg)`` (19.999999999999996) lands on the boundary's sector.
_BOUNDARY_TOLERANCE = 1e-9

#: Wall order in the observation: east (+x), north (+y), west (-x), south (-y), i.e. the walls at
#: 0, 90, 180 and 270 degrees.
WALL_NAMES = ("east", "north", "west", "south")


def sector_of_angle(angle_degrees: np.ndarray | float, n_sectors: int) -> np.ndarray:
    """The sector index of angles in degrees (any real value; wrapped to ``[0, 360)``).

    Sector ``q`` covers ``[q * w, (q + 1) * w)`` with ``w = 360 / n_sectors``: a point exactly on
    a boundary belongs to the sector that starts there (20 degrees is sector 1 of 18).

    :param angle_degrees: angles in degrees
    :param n_sectors: number of equal sectors
    :return: int64 array of sector indices in ``[0, n_sectors)``, the shape of ``angle_degrees``
    """
    width = 360.0 / n_sectors
    index = np.floor(np.mod(angle_degrees, 360.0) / width + _BOUNDARY_TOLERANCE).astype(np.int64)
    # mod(-1e-14, 360) rounds to 360.0, which is sector 0 again.
    return np.mod(index, n_sectors)


def sector_indices(dx: np.ndarray, dy: np.ndarray, n_sectors: int) -> np.ndarray:
    """The sector of the vector ``(dx, dy)`` from a rover to an object (``(0, 0)`` is sector 0).

    The same convention as :func:`sector_of_angle`, computed in radians without a ``mod`` of
    floats: the angle in ``[-pi, pi]`` is shifted by one full turn so that the int cast floors.

    :param dx: x offsets, any shape
    :param dy: y offsets, the shape of ``dx``
    :param n_sectors: number of equal sectors
    :return: int64 sector indices, the shape of ``dx``
    """
    turns = np.arctan2(dy, dx) * (n_sectors / (2.0 * np.pi)) + (n_sectors + _BOUNDARY_TOLERANCE)
    return turns.astype(np.int64) % n_sectors


def wall_distances(rover_positions: np.ndarray, width: float, height: float, observation_radius: float) -> np.ndarray:
    """Each rover's distance to the east, north, west and south walls, or -1 beyond the radius.

    A wall exactly at the observation radius is seen (its reading is the radius).

    :param rover_positions: ``(n_rovers, 2)`` positions in ``[0, width] x [0, height]``
    :param width: world width (the east wall is at ``x = width``)
    :param height: world height (the north wall is at ``y = height``)
    :param observation_radius: how far the wall sensor reaches
    :return: ``(n_rovers, 4)`` float64 readings
    """
    x, y = rover_positions[:, 0], rover_positions[:, 1]
    distances = np.stack((width - x, height - y, x, y), axis=1)
    return np.where(distances <= observation_radius, distances, -1.0)


class SectorSensors:
    """Every rover's observation at once, for one sensor configuration.

    The constants that depend only on the configuration (bin layout, self mask, weights) are
    computed once here, so that :meth:`observe` costs a few dozen numpy calls whatever the number
    of rovers. The object holds no episode state: ``observe`` is a pure function of its inputs.

    :param n_rovers: number of rovers
    :param poi_values: ``(n_pois,)`` the POIs' values (their sensor weights)
    :param width: world width
    :param height: world height
    :param n_sectors: sectors per sensor
    :param observation_radius: objects and walls farther than this are not sensed
    :param sensor_model: one of :data:`SENSOR_MODELS`
    :param min_distance: distances are clipped below at this value
    :param distance_power: the contribution falls off as ``1 / d ** distance_power``
    """

    def __init__(
        self,
        n_rovers: int,
        poi_values: np.ndarray,
        width: float,
        height: float,
        n_sectors: int = 18,
        observation_radius: float = 20.0,
        sensor_model: str = "summed",
        min_distance: float = 1.0,
        distance_power: float = 2.0,
    ) -> None:
        if sensor_model not in SENSOR_MODELS:
            raise ValueError(f"sensor_model must be one of {SENSOR_MODELS}, got {sensor_model!r}.")
        poi_values = np.asarray(poi_values, dtype=np.float64)
        n_pois = poi_values.shape[0]
        self.n_rovers, self.n_pois, self.n_sectors = n_rovers, n_pois, n_sectors
        self.width, self.height, self.observation_radius = float(width), float(height), float(observation_radius)
        self.sensor_model, self.min_distance, self.distance_power = (
            sensor_model,
            float(min_distance),
            float(distance_power),
        )
        self.obs_dim = 2 * n_sectors + 4
        self._radius_sq = self.observation_radius**2
        # inf on a rover's own entry: it is then out of range and contributes 0.
        self._self_mask = np.zeros((n_rovers, n_rovers + n_pois))
        self._self_mask[:, :n_rovers][np.eye(n_rovers, dtype=bool)] = np.inf
        self._weights = np.concatenate((np.ones(n_rovers), poi_values))
        channels = np.repeat(np.array([0, 1]), (n_rovers, n_pois))
        self._bin_base = (np.arange(n_rovers)[:, None] * 2 + channels) * n_sectors
        self._n_bins = n_rovers * 2 * n_sectors
        self._world_size = np.array([self.width, self.height])
        self._offsets_cache: dict[tuple[int, ...], np.ndarray] = {}

    def observe(self, rover_positions: np.ndarray, poi_positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Observe from the given positions, in one world or in a batch of worlds at once.

        :param rover_positions: ``(..., n_rovers, 2)``; leading dimensions index the worlds
        :param poi_positions: ``(..., n_pois, 2)``, the same leading dimensions
        :return: the observations ``(..., n_rovers, 2 * n_sectors + 4)`` float32, and the rover-to-POI
            distances ``(..., n_rovers, n_pois)`` (the rewards need them too)
        """
        n_rovers, n_sectors = self.n_rovers, self.n_sectors
        lead = rover_positions.shape[:-2]
        objects = np.concatenate((rover_positions, poi_positions), axis=-2)
        offsets = objects[..., None, :, :] - rover_positions[..., :, None, :]
        dx, dy = offsets[..., 0], offsets[..., 1]
        distances = np.hypot(dx, dy)
        masked = distances + self._self_mask
        visible = masked <= self.observation_radius
        falloff = np.maximum(masked, self.min_distance)
        falloff = falloff * falloff if self.distance_power == 2.0 else falloff**self.distance_power
        contributions = self._weights / falloff
        bins = self._bin_base + sector_indices(dx, dy, n_sectors)
        if lead:
            # Each world gets its own block of bins, so one bincount serves the whole batch.
            bins += self._world_bin_offsets(lead)
        observations = np.empty((*lead, n_rovers, self.obs_dim), dtype=np.float32)
        observations[..., : 2 * n_sectors] = self._combine(bins, contributions, masked, visible, lead)
        # The walls [W - x, H - y, x, y] are the last four columns, cut at the radius in place.
        walls = observations[..., 2 * n_sectors :]
        walls[..., :2] = self._world_size - rover_positions
        walls[..., 2:] = rover_positions
        np.putmask(walls, walls > self.observation_radius, -1.0)
        return observations, distances[..., n_rovers:]

    def _world_bin_offsets(self, lead: tuple[int, ...]) -> np.ndarray:
        cached = self._offsets_cache.get(lead)
        if cached is None:
            n_worlds = math.prod(lead)
            cached = (np.arange(n_worlds) * self._n_bins).reshape(*lead, 1, 1)
            self._offsets_cache[lead] = cached
        return cached

    def _combine(
        self,
        bins: np.ndarray,
        contributions: np.ndarray,
        distances: np.ndarray,
        visible: np.ndarray,
        lead: tuple[int, ...] = (),
    ) -> np.ndarray:
        n_bins = self._n_bins * math.prod(lead)
        if self.sensor_model == "summed":
            readings = np.bincount(bins.ravel(), (contributions * visible).ravel(), minlength=n_bins)
        elif self.sensor_model == "density":
            sums = np.bincount(bins.ravel(), (contributions * visible).ravel(), minlength=n_bins)
            counts = np.bincount(bins.ravel(), visible.ravel().astype(np.float64), minlength=n_bins)
            readings = sums / np.maximum(counts, 1.0)
        else:
            # Sort the visible objects by (bin, distance): the first of each bin is its closest object.
            seen = visible.ravel()
            seen_bins = bins.ravel()[seen]
            order = np.lexsort((distances.ravel()[seen], seen_bins))
            sorted_bins = seen_bins[order]
            first = np.ones(sorted_bins.shape, dtype=bool)
            first[1:] = sorted_bins[1:] != sorted_bins[:-1]
            readings = np.zeros(n_bins)
            readings[sorted_bins[first]] = contributions.ravel()[seen][order][first]
        return readings.reshape(*lead, self.n_rovers, 2 * self.n_sectors)


def rover_observations(
    rover_positions: np.ndarray,
    poi_positions: np.ndarray,
    poi_values: np.ndarray,
    width: float,
    height: float,
    n_sectors: int = 18,
    observation_radius: float = 20.0,
    sensor_model: str = "summed",
    min_distance: float = 1.0,
    distance_power: float = 2.0,
) -> np.ndarray:
    """Every rover's observation: rover sectors, POI sectors, then the four wall readings.

    A one-off form of :class:`SectorSensors` (same parameters, plus the positions).

    :return: ``(n_rovers, 2 * n_sectors + 4)`` float32 observations
    """
    rover_positions = np.asarray(rover_positions, dtype=np.float64)
    poi_positions = np.asarray(poi_positions, dtype=np.float64)
    sensor = SectorSensors(
        rover_positions.shape[0],
        poi_values,
        width,
        height,
        n_sectors,
        observation_radius,
        sensor_model,
        min_distance,
        distance_power,
    )
    return sensor.observe(rover_positions, poi_positions)[0]
