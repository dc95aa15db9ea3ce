"""Flat and steep ground: where the slope is too small to steer by, or too steep to drive.

The power controller (6) steers relative to grad h and divides by |grad h|^p; at a peak, a
pit, a saddle or a flat valley floor grad h vanishes and the controller is undefined. A real
robot reads its slope from its tilt, which it cannot resolve below some angle. convnav
therefore counts ground as *flat* where

    |grad h| < tan(min_slope),    min_slope = 1 degree by default

(``hill.min_slope`` when the hill sets one: a DEM's ``min_slope_deg``; the paper hill's
slope is at least 45 degrees everywhere, so it has no flat ground). What happens there:

* the simulator stops a particle that reaches flat ground (it stays where it stopped, and
  the result names it in ``stalled``); the nominal robot reaching flat ground ends the
  simulation with an error naming the point, since the plan cannot be executed;
* the planners keep off it, with a margin: on hills that can be flat (grids and DEMs),
  T-OPT bounds |grad h| from below by ``PLANNING_FACTOR`` (3) times the threshold at every
  waypoint and RK4 substep, and the RRTs drop the candidate actions (and RRT* branches)
  whose midpoint or end is below it, so that the uncertainty cloud around a plan keeps
  some room too; a start on flat ground is refused by every planner
  (``convnav.planning.PlanningProblem``), while a goal square is reached on its ground
  that is not flat;
* a physics robot that senses a slope below the threshold stops its wheels.

Steep ground. On a hill with physical units (a DEM, where slopes are the terrain's own),
the robot of ``models/`` has a steepest slope it can climb, turn on and hold on:
``ROBOT_MAX_SLOPE_DEG`` = 20 degrees, measured in MuJoCo by
``benchmarks/traversability.py`` (at 20 degrees it climbs at 87% of its commanded speed and
a 10 s turn in place slides it 0.15 m; at 25 degrees the turn slides it 1.2 m downhill; at
30 degrees it slides and tips whatever it does). A DEM's
``max_slope_deg`` (default that limit) is ``hill.max_slope``: T-OPT bounds |grad h| from
above by it at every waypoint and RK4 substep, the RRTs drop actions whose midpoint or end
is steeper, and the simulator reports the steepest slope the nominal path crosses
(``path_max_slope_deg``). The paper hill and plain grid hills are abstract (their physical
slope depends on the testbed's scale), so they have no such bound.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.hill import Hill

DEFAULT_MIN_SLOPE_DEG = 1.0
DEFAULT_MIN_SLOPE = math.tan(math.radians(DEFAULT_MIN_SLOPE_DEG))


PLANNING_FACTOR = 3.0
ROBOT_MAX_SLOPE_DEG = 20.0


def max_slope(hill: Hill) -> float | None:
    """tan of the steepest slope the robot may drive on this hill, or None (no bound)."""
    value = getattr(hill, "max_slope", None)
    return None if value is None else float(value)


def planning_slope(hill: Hill) -> float:
    """The smallest |grad h| the planners let a path reach on this hill: PLANNING_FACTOR
    times the flat threshold, or 0 on a hill that declares it has no flat ground
    (``hill.has_flat_ground`` False: the paper hill, whose slope is at least 1)."""
    if not getattr(hill, "has_flat_ground", True):
        return 0.0
    return PLANNING_FACTOR * min_slope(hill)


def min_slope(hill: Hill) -> float:
    """tan of the slope below which ground counts as flat on this hill (|grad h| units)."""
    value = getattr(hill, "min_slope", None)
    return DEFAULT_MIN_SLOPE if value is None else float(value)


def is_flat(hill: Hill, q: ArrayLike) -> NDArray[np.bool_]:
    """True where q (..., 2) lies on flat ground."""
    g = hill.gradient(q)
    return np.asarray(np.sum(g * g, axis=-1) < min_slope(hill) ** 2)
