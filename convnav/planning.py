"""A planning problem: a hill, a start, a goal square. Every planner takes one.

    problem = PlanningProblem(hill, start=(x0, y0), goal=(x1, y1), goal_half_width=0.05)

The goal is the square |x - gx| <= eta, |y - gy| <= eta with eta = ``goal_half_width``
(plan units), as in PLAN_FORMAT.md. Construction checks that start and goal are finite
points inside the hill's domain, that the start is not on flat ground (``convnav.flat``:
the controller is undefined there) and that eta > 0, so no planner repeats those checks.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.errors import InvalidParameterError, check_number
from convnav.flat import is_flat, min_slope
from convnav.hill import Hill
from convnav.plan import DEFAULT_GOAL_HALF_WIDTH

FloatArray = NDArray[np.float64]


def _endpoint(hill: Hill, name: str, point: ArrayLike) -> FloatArray:
    try:
        a = np.array(point, dtype=float)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"`{name}` must be two finite numbers, got {point!r}") \
            from None
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise InvalidParameterError(f"`{name}` must be two finite numbers, got {point!r}")
    if not hill.domain.contains(a):
        d = hill.domain
        raise InvalidParameterError(
            f"`{name}` {a.tolist()} lies outside the map "
            f"[{d.x_min}, {d.x_max}] x [{d.y_min}, {d.y_max}]"
        )
    if name == "start" and bool(is_flat(hill, a)):
        deg = [math.degrees(math.atan(s)) for s in (float(np.hypot(*hill.gradient(a))),
                                                    min_slope(hill))]
        raise InvalidParameterError(
            f"`start` {a.tolist()} lies on flat ground (slope {deg[0]:.3g} deg, under the "
            f"hill's {deg[1]:.3g} deg: the controller has no slope to steer by there, "
            "convnav.flat)")
    a.setflags(write=False)
    return a


class PlanningProblem:
    """Start q_0 and goal centre (each (2,), read-only, plan units) on ``hill``, and the goal
    square's half width eta. Built once, never changed."""

    __slots__ = ("goal", "goal_half_width", "hill", "start")

    def __init__(self, hill: Hill, start: ArrayLike, goal: ArrayLike,
                 goal_half_width: float = DEFAULT_GOAL_HALF_WIDTH) -> None:
        self.hill = hill
        self.start = _endpoint(hill, "start", start)
        self.goal = _endpoint(hill, "goal", goal)
        self.goal_half_width = check_number("goal_half_width", goal_half_width, low=0.0,
                                            strict=True)

    def in_goal(self, q: FloatArray) -> bool:
        """True when the point q (2,) lies in the goal square."""
        eta = self.goal_half_width
        return bool(abs(q[0] - self.goal[0]) <= eta and abs(q[1] - self.goal[1]) <= eta)

    @property
    def start_point(self) -> tuple[float, float]:
        """The start as a plan's (x, y) tuple."""
        return (float(self.start[0]), float(self.start[1]))

    @property
    def goal_point(self) -> tuple[float, float]:
        """The goal centre as a plan's (x, y) tuple."""
        return (float(self.goal[0]), float(self.goal[1]))
