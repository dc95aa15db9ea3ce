"""J_accel from a plan alone (eq. 19), and geometry helpers."""

from __future__ import annotations

import math

import numpy as np

from convnav.geometry import convex_hull_area, polyline_length
from convnav.metrics import acceleration_cost
from convnav.plan import Plan, Segments
from convnav.simulate import simulate
from tests.problems import PAPER


def _plan(theta, p, alpha, duration) -> Plan:
    return Plan(hill={"kind": "paper"}, start=(0.1, 1.0), goal=(0.1, 1.0),
                segments=Segments(theta=theta, p=p, alpha=alpha, duration=duration))


def _velocity(q, theta, p, alpha) -> np.ndarray:
    g = PAPER.gradient(q)
    ang = math.atan2(g[1], g[0]) + theta
    return alpha * np.linalg.norm(g) ** (1 - p) * np.array([math.cos(ang), math.sin(ang)])


def test_acceleration_cost_by_hand() -> None:
    plan = _plan([0.2, 1.0, -0.5], [1.0, 0.5, 1.7], [0.03, 0.02, 0.05], [1.0, 2.0, 0.5])
    res = simulate(plan)
    b = res.boundaries
    v = [_velocity(b[k], *(getattr(plan.segments, n)[k] for n in ("theta", "p", "alpha")))
         for k in range(3)]
    expect = 1e5 * (np.sum((v[1] - v[0]) ** 2) + np.sum((v[2] - v[1]) ** 2)) / 2
    assert abs(acceleration_cost(plan, b, PAPER) - expect) < 1e-12 * expect


def test_acceleration_cost_is_zero_for_one_segment_and_scales_quadratically() -> None:
    one = _plan([0.2], [1.0], [0.03], [1.0])
    assert acceleration_cost(one, simulate(one).boundaries, PAPER) == 0.0
    base = _plan([0.2, 1.0], [1.0, 1.0], [0.03, 0.02], [1.0, 1.0])
    fast = _plan([0.2, 1.0], [1.0, 1.0], [0.06, 0.04], [0.5, 0.5])  # same path, twice as fast
    jb = acceleration_cost(base, simulate(base).boundaries, PAPER)
    jf = acceleration_cost(fast, simulate(fast).boundaries, PAPER)
    assert abs(jf / jb - 4.0) < 1e-6


def test_convex_hull_area() -> None:
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [0.2, 0.9]])
    assert convex_hull_area(sq) == 1.0
    assert convex_hull_area([[0, 0], [1, 1], [2, 2], [3, 3]]) == 0.0
    assert convex_hull_area([[0, 0], [1, 1]]) == 0.0
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(200, 2))
    from scipy.spatial import ConvexHull

    assert abs(convex_hull_area(pts) - ConvexHull(pts).volume) < 1e-12


def test_polyline_length() -> None:
    assert polyline_length([[0, 0], [3, 4], [3, 5]]) == 6.0
