"""The straight-line baseline: constant velocity from the start to the goal centre, p = 1.

This is the paper's method-1 shortest path before optimization: N waypoints evenly spaced
on the segment start -> goal, velocity v = (goal - start) / ((N - 1) dt) at every waypoint,
converted to (theta, alpha) at each waypoint with p = 1 (PLAN_FORMAT.md). Because the
heading relative to the gradient is held constant over each segment while the gradient
turns, the executed path bends slightly away from the chord (the Euler drift that T-OPT's
exact transcription removes); the simulator reports where it really ends.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from convnav.discretization import Discretization
from convnav.hill import Hill
from convnav.plan import Plan
from convnav.planning import PlanningProblem
from convnav.scale import default_goal_half_width
from convnav.waypoints import segments_from_waypoints, straight_line_waypoints


def straight_line_plan(
    hill: Hill,
    start: ArrayLike,
    goal: ArrayLike,
    grid: Discretization | None = None,
    *,
    goal_half_width: float | None = None,
) -> Plan:
    """The straight line to the goal centre at constant velocity, p = 1, on ``grid``; the
    goal half width defaults to ``default_goal_half_width``."""
    grid = grid or Discretization()
    eta = default_goal_half_width(hill) if goal_half_width is None else goal_half_width
    problem = PlanningProblem(hill, start, goal, eta)
    pos, vel = straight_line_waypoints(problem.start, problem.goal, grid)
    segments = segments_from_waypoints(hill, pos, vel, np.ones(grid.n), grid.dt)
    return Plan(
        hill=hill.spec(),
        start=problem.start_point,
        goal=problem.goal_point,
        segments=segments,
        goal_half_width=problem.goal_half_width,
        waypoints=pos,
        method="shortest",
        meta={"planner": "straight_line", "n": grid.n, "dt": grid.dt, "p": 1.0},
    )
