"""The proof that D_m < 0 along a path (convnav.pathcheck) against a dense reference: actions
built to hide a positive bump between their samples are never proven; random contracting
actions up to the longest any planner takes are proven only where a dense check agrees; the
derivative bounds hold at random points of random boxes."""

from __future__ import annotations

import numpy as np
import pytest

from convnav.controller import power_field
from convnav.divergence import contracting_headings, divergence_heading
from convnav.grid_hill import GridHill
from convnav.pathcheck import NOT_PROVEN, PROVEN, REFUTED, prove_segment
from tests.problems import PAPER

# (start, theta, p, alpha, duration): actions found by searching 200000 random ones of arc
# length 0.25 on the paper hill, whose D_m is negative at their start, middle and end but
# positive in between (dense max 1.2e-6, 3.0e-7, 3.5e-6, 7.3e-7 1/s).
BUMPS = [
    ((-0.8459788862569053, 2.107004750137923), 1.789247286670543, 1.8455116248138934,
     0.0036434685744353387, 250.0),
    ((-0.8964857302792453, 1.8442971680522322), 1.9467099364838107, 1.709838478578338,
     0.0028745897650095313, 250.0),
    ((1.842475969971404, 0.6327451838814463), 0.6284124464847611, 1.4033998923654005,
     0.0013224034347318653, 250.0),
    ((1.3113348445597226, 2.1379261228557818), -2.8725429634943196, 0.28556172142670655,
     0.0004708906966694732, 250.0),
]


def _dense(hill: object, q0: np.ndarray, theta: float, p: float, alpha: float, duration: float,
           steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, points and D_m of the action by classical RK4 with ``steps`` steps."""
    h = duration / steps
    q = np.array(q0, dtype=float)
    ts, qs = [0.0], [q.copy()]
    for i in range(steps):
        k1 = power_field(hill, q, theta, p, alpha)  # type: ignore[arg-type]
        k2 = power_field(hill, q + 0.5 * h * k1, theta, p, alpha)  # type: ignore[arg-type]
        k3 = power_field(hill, q + 0.5 * h * k2, theta, p, alpha)  # type: ignore[arg-type]
        k4 = power_field(hill, q + h * k3, theta, p, alpha)  # type: ignore[arg-type]
        q = q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ts.append((i + 1) * h)
        qs.append(q.copy())
    pts = np.array(qs)
    return np.array(ts), pts, divergence_heading(hill, pts, theta, p, alpha).maximum  # type: ignore[arg-type]


@pytest.mark.parametrize("bump", BUMPS)
def test_a_positive_bump_between_negative_samples_is_caught(bump: tuple) -> None:
    start, theta, p, alpha, duration = bump
    t, q, d = _dense(PAPER, np.array(start), theta, p, alpha, duration, 2000)
    assert d[[0, 1000, 2000]].max() < 0 < d.max()  # the samples hide it
    proof = prove_segment(PAPER, t[[0, 1000, 2000]], q[[0, 1000, 2000]], theta, p, alpha)
    assert proof.status == REFUTED and proof.max_sample >= 0


def test_random_contracting_actions_are_proven_only_where_a_dense_check_agrees() -> None:
    """Actions from random points, headed at the middle of their contracting interval
    (eq. 13), of arc length up to 0.35 (T-OPT's step bound, 0.25 per component, is the
    longest segment a planner takes), sampled at their start, middle and end."""
    rng = np.random.default_rng(11)
    counts = {PROVEN: 0, REFUTED: 0, NOT_PROVEN: 0}
    for _ in range(120):
        q0 = PAPER.domain.sample(rng, 1)[0]
        p = float(rng.choice([rng.uniform(0.0, 0.9), rng.uniform(1.1, 2.0)]))
        iv = contracting_headings(PAPER, q0, p)
        if not iv.exists:
            continue
        theta = float(iv.center + rng.uniform(-0.6, 0.6) * iv.half_width)
        g = float(np.linalg.norm(PAPER.gradient(q0)))
        alpha = g ** (p - 1.0) * 1e-3  # 1e-3 plan units / s at the start
        duration = float(rng.uniform(20.0, 350.0))
        t, q, d = _dense(PAPER, q0, theta, p, alpha, duration, 800)
        idx = [0, 400, 800]
        proof = prove_segment(PAPER, t[idx], q[idx], theta, p, alpha)
        counts[proof.status] += 1
        if proof.status == PROVEN:
            assert d.max() < 0, (q0, theta, p)
            assert proof.max_bound < 0 and proof.max_bound >= d.max() - 1e-12
        if d.max() >= 0:
            assert proof.status != PROVEN
    assert counts[PROVEN] >= 20 and counts[REFUTED] >= 2, counts


@pytest.mark.parametrize("kind", ["paper", "grid"])
def test_the_derivative_bounds_hold_inside_their_boxes(kind: str) -> None:
    rng = np.random.default_rng(3)
    if kind == "paper":
        hill = PAPER
    else:
        z = rng.normal(size=(20, 25)).cumsum(0).cumsum(1) * 0.1
        hill = GridHill(z, (0, 2.4), (0, 1.9))  # type: ignore[assignment]
    d = hill.domain
    centres = rng.uniform([d.x_min + 0.2, d.y_min + 0.2], [d.x_max - 0.2, d.y_max - 0.2],
                          (100, 2))
    half = rng.uniform(0.01, 0.1, (100, 1))
    h_max, t_max = hill.derivative_bounds(centres - half, centres + half)
    for i in range(100):
        if not np.isfinite(h_max[i]):
            continue
        q = rng.uniform(centres[i] - half[i], centres[i] + half[i], (200, 2))
        assert np.linalg.norm(hill.hessian(q), axis=(1, 2)).max() <= h_max[i]
        assert np.all(np.linalg.norm(hill.third_derivatives(q), axis=(1, 2)).max(0)
                      <= t_max[i])
