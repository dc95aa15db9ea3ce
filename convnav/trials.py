"""Seeded random start/goal pairs on a hill's domain (paper sec. 3.1).

Every benchmark and the experiment use these, so that comparisons between methods are
paired: the same seed gives the same pairs everywhere.

On the paper hill the pairs are uniform on the map, as in the paper. On any other hill
(``terrain_pairs``; a DEM above all) they are drawn the same way and kept only when they
suit the terrain: both points at least 5% of the map's smaller side inside its edge, on
ground the planners may use (slope between twice their floor and the robot's limit,
``convnav.flat``: away from peaks, pits, saddles and flat floors), the distance between
them within ``distance`` (fractions of the smaller side, 0.3 to 0.8 by default), and joined
by ground the robot can drive: the lattice over slopes inside the planners' window
(``convnav.cellpath.TraversableGround``, the one T-OPT's guess on rough ground uses)
connects them. A pair that no drivable path joins tests no planner: on a crop of the
Jacksboro DEM resampled to 180 m cells (slope 95th percentile 21.8 degrees against the
robot's 20), 27 of the first 50 pairs drawn without this had none; on the shipped crop
every pair has one, so its pairs are unchanged.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from convnav.errors import InvalidParameterError
from convnav.hill import Hill

EDGE_FRACTION = 0.05
DEFAULT_DISTANCE = (0.3, 0.8)
MAX_DRAWS_PER_PAIR = 2000


def random_pairs(hill: Hill, n: int, seed: int = 0) -> NDArray[np.float64]:
    """n (start, goal) pairs, shape (n, 2, 2): [i, 0] is start i, [i, 1] its goal."""
    rng = np.random.default_rng(seed)
    pts = hill.domain.sample(rng, 2 * n)
    return pts.reshape(n, 2, 2)


def terrain_pairs(hill: Hill, n: int, seed: int = 0,
                  distance: tuple[float, float] = DEFAULT_DISTANCE) -> NDArray[np.float64]:
    """n (start, goal) pairs suited to the terrain (module docstring), shape (n, 2, 2).
    InvalidParameterError when the terrain has too little usable ground to find them."""
    from convnav.cellpath import TraversableGround
    from convnav.flat import max_slope, planning_slope
    from convnav.scale import working_hill

    lo, hi = float(distance[0]), float(distance[1])
    if not (0.0 <= lo < hi):
        raise InvalidParameterError(f"`distance` must be [low, high] with 0 <= low < high "
                                    f"(fractions of the map's smaller side), got {distance}")
    d = hill.domain
    side = min(d.x_max - d.x_min, d.y_max - d.y_min)
    m = EDGE_FRACTION * side
    floor = 2.0 * planning_slope(hill)
    ceiling = max_slope(hill)
    work, s = working_hill(hill)  # the lattice's spacing is in map units
    ground = TraversableGround(work, planning_slope(work), max_slope(work) or np.inf)
    rng = np.random.default_rng(seed)
    out: list[NDArray[np.float64]] = []
    draws = 0
    while len(out) < n:
        if draws > MAX_DRAWS_PER_PAIR * n:
            raise InvalidParameterError(
                f"hill: only {len(out)} of {n} start/goal pairs found in {draws} draws on "
                f"usable ground at {lo:g}-{hi:g} of the map's side apart and joined by "
                "drivable ground; the terrain is too flat or too steep for the robot there "
                "(choose another crop)")
        draws += 1
        pair = rng.uniform([d.x_min + m, d.y_min + m], [d.x_max - m, d.y_max - m], (2, 2))
        gap = float(np.linalg.norm(pair[1] - pair[0])) / side
        if not lo <= gap <= hi:
            continue
        g = np.linalg.norm(hill.gradient(pair), axis=-1)
        if np.any(g < floor) or (ceiling is not None and np.any(g > ceiling)):
            continue
        if not ground.connects(pair[0] / s, pair[1] / s):
            continue
        out.append(pair)
    return np.asarray(out)


def experiment_pairs(hill: Hill, n: int, seed: int = 0,
                     distance: tuple[float, float] | None = None) -> NDArray[np.float64]:
    """The experiment's pairs: the paper's uniform draw on the paper hill, else
    ``terrain_pairs`` (``distance``: its range, DEFAULT_DISTANCE when None; the paper
    hill's draw has none, and a range given for it is refused)."""
    if not getattr(hill, "has_flat_ground", True):
        if distance is not None:
            raise InvalidParameterError("`distance` applies to terrain pairs (a grid or DEM "
                                        "hill); the paper hill's pairs are uniform on its map")
        return random_pairs(hill, n, seed)
    return terrain_pairs(hill, n, seed, DEFAULT_DISTANCE if distance is None else distance)
