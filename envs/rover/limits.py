"""The rover domain's size limits: options whose memory or time per step would explode are refused at construction.

A step's sensors compare every rover with every rover and POI, sector by sector, and its difference
and D++ rewards score a counterfactual team per rover (and per extra copy of it, up to the coupling):
``(1 + n_rovers + (coupling - 1) * n_rovers) x (n_rovers + coupling - 1) x n_pois`` distances a world,
for every world of a batch at once. The counts are bounded one by one, and that array by
:data:`MAX_COUNTERFACTUAL_BYTES` (100 rovers, 1,000 POIs and D++ made 162 MB a step and took 0.7 s).
"""

from __future__ import annotations

from typing import Any

from sb3_maddpg.envs.checks import limited_option

#: The most rovers (the sensors compare every rover with every other, sector by sector).
MAX_ROVERS = 100
#: The most POIs (every rover senses and scores every POI each step).
MAX_POIS = 1000
#: The most sensor sectors (one degree each; the observation has ``2 * n_sectors + 4`` values).
MAX_SECTORS = 360
#: The most worlds of a batch (each is an env object of its own, and every step scores all of them at once).
MAX_WORLDS = 4096
#: The largest array of counterfactual distances a step may score, all worlds together (float64 bytes).
MAX_COUNTERFACTUAL_BYTES = 64 * 2**20

_WHERE = "sb3_maddpg.envs.rover.limits"


def check_counts(n_rovers: Any, n_pois: Any, n_sectors: Any) -> None:
    """``n_rovers``, ``n_pois`` and ``n_sectors``: whole numbers from 1 to their limits.

    :raises ValueError: for a non-integer (``inf``, ``1.5``) or a count out of range, naming the limit
    """
    limited_option("n_rovers", n_rovers, MAX_ROVERS, f"the sensors compare every pair of rovers; {_WHERE}.MAX_ROVERS")
    limited_option("n_pois", n_pois, MAX_POIS, f"every rover senses and scores every POI each step; {_WHERE}.MAX_POIS")
    limited_option("n_sectors", n_sectors, MAX_SECTORS, f"one-degree sectors at the limit; {_WHERE}.MAX_SECTORS")


def counterfactual_bytes(n_rovers: int, n_pois: int, coupling: int, reward: str, n_envs: int = 1) -> int:
    """The bytes of one step's team distances, the real team and the counterfactual ones
    (:func:`~sb3_maddpg.envs.rover.rewards.counterfactual_distances`), for ``n_envs`` worlds."""
    removals, additions = reward in ("difference", "dpp"), reward == "dpp"
    n_variants = 1 + (n_rovers if removals else 0) + (n_rovers * (coupling - 1) if additions else 0)
    rows = n_rovers + (coupling - 1 if additions else 0)
    return 8 * n_envs * n_variants * rows * n_pois


def check_counterfactual_size(n_rovers: int, n_pois: int, coupling: int, reward: str, n_envs: int = 1) -> None:
    """Refuse a reward whose step would score more than :data:`MAX_COUNTERFACTUAL_BYTES` of team distances.

    :raises ValueError: naming the options, the estimate and the limit
    """
    size = counterfactual_bytes(n_rovers, n_pois, coupling, reward, n_envs)
    if size > MAX_COUNTERFACTUAL_BYTES:
        worlds = f", n_envs={n_envs}" if n_envs > 1 else ""
        raise ValueError(
            f"reward={reward!r} with n_rovers={n_rovers}, n_pois={n_pois}, coupling={coupling}{worlds} scores "
            f"{size / 2**20:,.0f} MiB of team distances a step, above the limit of "
            f"{MAX_COUNTERFACTUAL_BYTES / 2**20:,.0f} MiB ({_WHERE}.MAX_COUNTERFACTUAL_BYTES): use fewer rovers, "
            "POIs or worlds, a smaller coupling, or reward='global' or 'local'."
        )
