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
from convnav.errors import InvalidParameterError
from convnav.hill import Hill
from convnav.plan import DEFAULT_GOAL_HALF_WIDTH, Plan, segments_from_waypoints


def check_endpoints(hill: Hill, start: ArrayLike, goal: ArrayLike) -> tuple[np.ndarray, ...]:
    """Start and goal as finite (2,) arrays inside the hill's domain, or a clear error."""
    out = []
    for name, pt in (("start", start), ("goal", goal)):
        a = np.asarray(pt, dtype=float)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise InvalidParameterError(f"`{name}` must be two finite numbers, got {pt!r}")
        if not hill.domain.contains(a):
            d = hill.domain
            raise InvalidParameterError(
                f"`{name}` {a.tolist()} lies outside the map "
                f"[{d.x_min}, {d.x_max}] x [{d.y_min}, {d.y_max}]"
            )
        out.append(a)
    return tuple(out)


def straight_line_plan(
    hill: Hill,
    start: ArrayLike,
    goal: ArrayLike,
    grid: Discretization | None = None,
    *,
    goal_half_width: float = DEFAULT_GOAL_HALF_WIDTH,
) -> Plan:
    """The straight line to the goal centre at constant velocity, p = 1, on ``grid``."""
    grid = grid or Discretization()
    q0, q1 = check_endpoints(hill, start, goal)
    s = np.linspace(0.0, 1.0, grid.n)[:, None]
    pos = q0 + s * (q1 - q0)
    vel = np.broadcast_to((q1 - q0) / grid.horizon, pos.shape)
    segments = segments_from_waypoints(hill, pos, vel, np.ones(grid.n), grid.dt)
    return Plan(
        hill=hill.spec(),
        start=(float(q0[0]), float(q0[1])),
        goal=(float(q1[0]), float(q1[1])),
        segments=segments,
        goal_half_width=goal_half_width,
        waypoints=pos,
        method="shortest",
        meta={"planner": "straight_line", "n": grid.n, "dt": grid.dt, "p": 1.0},
    )
