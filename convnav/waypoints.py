"""Waypoints (x, y, vx, vy, p) on a time grid, and the plan segments they stand for.

T-OPT's decision variables and the straight-line baseline are waypoints: N positions q_i,
velocities v_i [plan units / s] and powers p_i at a time step dt [s]. Segment k (k < N - 1)
runs the power controller with the (theta_k, alpha_k) that make its velocity v_k at q_k
(PLAN_FORMAT.md).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.controller import action_from_velocity
from convnav.discretization import Discretization
from convnav.errors import PlanFormatError
from convnav.hill import Hill
from convnav.plan import Segments

FloatArray = NDArray[np.float64]


def straight_line_waypoints(
    start: ArrayLike, goal: ArrayLike, grid: Discretization
) -> tuple[FloatArray, FloatArray]:
    """N waypoints evenly spaced on the segment start -> goal, and the constant velocity
    (goal - start) / ((N - 1) dt) at each: positions and velocities, both (N, 2)."""
    q0, q1 = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    s = np.linspace(0.0, 1.0, grid.n)[:, None]
    positions = q0 + s * (q1 - q0)
    velocities = np.tile((q1 - q0) / grid.horizon, (grid.n, 1))
    return positions, velocities


def segments_from_waypoints(
    hill: Hill, positions: ArrayLike, velocities: ArrayLike, powers: ArrayLike, dt: float
) -> Segments:
    """Segments from T-OPT-style waypoints (x, y, vx, vy, p) and a time step dt [s].

    ``positions``, ``velocities`` (N, 2) and ``powers`` (N,): segment k (k < N - 1) uses
    waypoint k's velocity and power, converted at q_k as PLAN_FORMAT.md states. The last
    waypoint's velocity does not move the robot and is not used.
    """
    q = np.asarray(positions, dtype=float)
    v = np.asarray(velocities, dtype=float)
    pw = np.asarray(powers, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2 or q.shape[0] < 2:
        raise PlanFormatError(f"waypoint positions must have shape (N >= 2, 2), got {q.shape}")
    if v.shape != q.shape or pw.shape != q.shape[:1]:
        raise PlanFormatError(
            f"waypoint shapes disagree: positions {q.shape}, velocities {v.shape}, "
            f"powers {pw.shape}"
        )
    if not (math.isfinite(dt) and dt > 0.0):
        raise PlanFormatError(f"`dt` must be a finite number > 0, got {dt!r}")
    theta, alpha = action_from_velocity(hill, q[:-1], v[:-1], pw[:-1])
    return Segments(theta=theta, p=pw[:-1], alpha=alpha, duration=np.full(q.shape[0] - 1, dt))
