"""T-OPT in map units (``convnav.scale``): what goes into a solve and what comes out.

A ``Topt`` on a map that is not the paper's size solves on the scaled hill; its inputs
(start, goal, the goal half width, an initial plan or guess) are divided by s on the way in
and its result (the plan, the waypoint positions and velocities) multiplied by s on the
way out. Costs, statuses and times are unit-free and pass unchanged. On grid hills the RK4
substeps per segment follow the grid's cell size (``substeps_for``).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from convnav.hill import Hill
from convnav.plan import Plan
from convnav.scale import scale_plan
from convnav.topt.problem import Guess
from convnav.topt.result import ToptResult


def init_in_map_units(init: Plan | Guess | None, s: float,
                      work_spec: dict[str, Any]) -> Plan | Guess | None:
    """An initial plan or guess (plan units) in map units (positions and speeds / s)."""
    if init is None or s == 1.0:
        return init
    if isinstance(init, Plan):
        return scale_plan(init, 1.0 / s, work_spec)
    if isinstance(init, Guess):
        return Guess(init.positions / s, init.velocities / s, init.powers, init.source)
    return init


def result_in_plan_units(res: ToptResult, s: float, hill_spec: dict[str, Any]) -> ToptResult:
    """A result found in map units, in plan units (positions, velocities, the plan)."""
    if s == 1.0:
        return res
    meta = {**res.plan.meta, "map_units": {"scale": s, "note": "solved on the map divided "
                                                              "by scale (convnav.scale)"}}
    return replace(res, plan=scale_plan(res.plan, s, hill_spec, meta),
                   positions=res.positions * s, velocities=res.velocities * s)


# On a grid hill the flow turns from cell to cell: T-OPT's RK4 substeps must resolve the
# cells a segment crosses, or the optimized path is not the executed one (on the Jacksboro
# DEM, 2 substeps per 50 m segment over 74-92 m cells: plans that converge and miss their
# goal square when simulated; 6 per cell: 3 of 4 such pairs reach it, one is infeasible).
SUBSTEPS_PER_CELL = 6
MAX_SUBSTEPS = 8
DETOUR = 1.5  # the path's length over the straight distance, for the estimate


def substeps_for(hill: Hill, start: ArrayLike, goal: ArrayLike, n: int, least: int) -> int:
    """RK4 substeps per segment: ``least`` on analytic hills; on a grid hill enough that a
    substep of the expected segment (the straight distance x DETOUR over n - 1) spans at
    most 1 / SUBSTEPS_PER_CELL of a cell, at most MAX_SUBSTEPS."""
    shape = getattr(hill, "shape", None) or getattr(getattr(hill, "inner", None), "shape", None)
    if shape is None:
        return least
    d = hill.domain
    cell = min((d.x_max - d.x_min) / max(shape[1] - 1, 1),
               (d.y_max - d.y_min) / max(shape[0] - 1, 1))
    seg = DETOUR * float(np.linalg.norm(np.asarray(goal, float) - np.asarray(start, float)))
    need = math.ceil(SUBSTEPS_PER_CELL * seg / max(n - 1, 1) / cell)
    return max(least, min(need, MAX_SUBSTEPS))
