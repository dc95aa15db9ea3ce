"""T-OPT in map units (``convnav.scale``): what goes into a solve and what comes out.

A ``Topt`` on a map that is not the paper's size solves on the scaled hill; its inputs
(start, goal, the goal half width, an initial plan or guess) are divided by s on the way in
and its result (the plan, the waypoint positions and velocities) multiplied by s on the
way out. Costs, statuses and times are unit-free and pass unchanged.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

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
