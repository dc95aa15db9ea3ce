"""D_m along an executed path, proven between samples.

A segment's nominal path q(t) runs the controller (theta, p, alpha) for the segment's
duration; the simulator gives its points at the integrator's accepted steps (and, through
the integrator's dense output, anywhere between). D_m < 0 "along the whole path" needs more
than negative samples: between two samples a and b, Delta t apart, D_m could rise above
zero. ``prove_segment`` shows it cannot, or says where it could not show it.

The bound. Along the path, D_m(q(t)) is Lipschitz in t: |dD_m/dt| <= L v, with v a bound on
the speed |f| = alpha |g|^(1 - p) and L a bound on |grad_q D_m|, both over a box that holds
the path between a and b. So for t in [t_a, t_b]

    D_m(q(t)) <= min(D_a + L v (t - t_a), D_b + L v (t_b - t)) <= (D_a + D_b + L v Dt) / 2,

and the interval is proven when that is below zero. Otherwise it is split at its midpoint
(found by RK4 from the interval's start, ``advance_along``) and each half is tried, up to
``MAX_DEPTH`` splits and ``MAX_INTERVALS`` intervals per segment; a negative bound
everywhere proves the segment, a sample >= 0 refutes it, and a budget spent leaves it
*not proven*.

The constants. D_m = lambda_max(F), F = sym(J), J = alpha R(theta) |g|^-p P H with
P = I - p g g^T / |g|^2. By Weyl's inequality |d lambda_max| <= ||dF|| <= ||dJ||, and

    ||dJ / dq_k|| <= alpha (|p| g^(-p-1) H_max^2 P_max + g^-p (2 |p| H_max^2 / g
                             + P_max T_k)),   P_max = max(1, |1 - p|),

with g's powers taken at whichever end of [g_lo, g_hi] makes them largest, H_max a bound on
||H|| and T_k on ||dH/dq_k|| over the box, and L = sqrt(sum_k ||dJ/dq_k||^2). The hill
supplies H_max and T_k for a box (``derivative_bounds``): in closed form for the paper hill
(sin and cos bounded on the box's range of u = x (1 + y)), and for a spline from its
coefficients (the B-spline convex hull property on the derivative's coefficients, which are
differences of the surface's). g_lo = |g(c)| - H_max r and g_hi = |g(c)| + H_max r at the
box's centre c, r its half diagonal. The box around a and b is grown until it holds every
point within v Dt of a (v computed on the box itself). Everything is rigorous but for the
integrator's own error on the sample points (about its tolerance, 1e-8 relative) and the
RK4 error of the split points (16 steps over a fraction of an integrator step).

A hill without ``derivative_bounds`` gets "not proven" for every segment that is not
refuted by a sample.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from convnav.controller import power_field
from convnav.divergence import divergence_heading
from convnav.errors import json_number
from convnav.hill import Hill

FloatArray = NDArray[np.float64]
PATH_SAMPLES_PER_STEP = 4  # D_m samples per accepted integrator step (its start included)
MAX_DEPTH = 14  # splits of one integrator step (a step of 50 s down to ~3 ms)
MAX_INTERVALS = 200_000  # intervals tried per segment before it is left "not proven"
ADVANCE_STEPS = 16
PROVEN, REFUTED, NOT_PROVEN = "proven", "refuted", "not_proven"


def segment_max_dm(hill: Hill, t: FloatArray, q: FloatArray, theta: float, p: float,
                   alpha: float) -> float:
    """The largest D_m of one segment's nominal, at its accepted steps t (T,), q (T, 2)
    and PATH_SAMPLES_PER_STEP - 1 interior points of each step, placed on the cubic
    Hermite interpolant of the step's end points and the controller's velocity there
    (fourth-order accurate, like the integrator's own dense output)."""
    f = power_field(hill, q, theta, p, alpha)
    h = np.diff(t)[:, None]
    s = np.arange(1, PATH_SAMPLES_PER_STEP) / PATH_SAMPLES_PER_STEP
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    mid = (h00[None, :, None] * q[:-1, None] + h10[None, :, None] * (h * f[:-1])[:, None]
           + h01[None, :, None] * q[1:, None] + h11[None, :, None] * (h * f[1:])[:, None])
    pts = np.concatenate([q, mid.reshape(-1, 2)])
    return float(np.max(divergence_heading(hill, pts, theta, p, alpha).maximum))


@dataclass(frozen=True)
class SegmentProof:
    """The outcome for one segment: ``status`` (proven, refuted or not_proven), the
    largest sampled D_m, the largest proven upper bound between samples (-inf when none
    was needed) and how many intervals were tried."""

    status: str
    max_sample: float
    max_bound: float
    intervals: int


def _dm(hill: Hill, q: FloatArray, theta: float, p: float, alpha: float) -> FloatArray:
    return np.asarray(divergence_heading(hill, q, theta, p, alpha).maximum, dtype=float)


def lipschitz_bound(hill: Hill, lo: FloatArray, hi: FloatArray, p: float,
                    alpha: float) -> tuple[FloatArray, FloatArray]:
    """(L, v) (n,): bounds on |grad_q D_m| and on the speed over the boxes [lo, hi] (n, 2)
    for the controller (p, alpha); inf where the hill gives no bounds or |g| may vanish."""
    n = lo.shape[0]
    bounds = getattr(hill, "derivative_bounds", None)
    if bounds is None:
        return np.full(n, np.inf), np.full(n, np.inf)
    h_max, t_k = bounds(lo, hi)
    c = 0.5 * (lo + hi)
    r = 0.5 * np.linalg.norm(hi - lo, axis=1)
    g_c = np.linalg.norm(hill.gradient(c), axis=1)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        g_lo, g_hi = g_c - h_max * r, g_c + h_max * r
        usable = (g_lo > 0.0) & np.isfinite(g_hi)
        g_lo = np.where(usable, g_lo, 1.0)
        g_hi = np.where(usable, g_hi, 1.0)

        def pw(e: float) -> FloatArray:  # max of g^e over [g_lo, g_hi]
            return np.maximum(g_lo**e, g_hi**e)

        p_max = max(1.0, abs(1.0 - p))
        terms = alpha * (abs(p) * pw(-p - 1.0)[:, None] * (h_max * h_max * p_max)[:, None]
                         + pw(-p)[:, None] * (2.0 * abs(p) * (h_max * h_max / g_lo)[:, None]
                                              + p_max * t_k))
        big_l = np.sqrt(np.sum(terms * terms, axis=1))
        v = alpha * pw(1.0 - p)
    return np.where(usable, big_l, np.inf), np.where(usable, v, np.inf)


def _interval_bounds(hill: Hill, qa: FloatArray, qb: FloatArray, da: FloatArray,
                     db: FloatArray, dt: FloatArray, p: float, alpha: float) -> FloatArray:
    """Upper bounds (n,) on D_m between samples a and b (inf where none can be found)."""
    reach = 2.0 * np.linalg.norm(qb - qa, axis=1) + 1e-12
    out = np.full(qa.shape[0], np.inf)
    todo = np.arange(qa.shape[0])
    for _ in range(6):  # grow each box until it holds every point within v dt of a
        if todo.size == 0:
            break
        lo = np.minimum(qa[todo], qb[todo]) - reach[todo, None]
        hi = np.maximum(qa[todo], qb[todo]) + reach[todo, None]
        big_l, v = lipschitz_bound(hill, lo, hi, p, alpha)
        fits = v * dt[todo] <= reach[todo]
        out[todo[fits]] = 0.5 * (da[todo[fits]] + db[todo[fits]]
                                 + big_l[fits] * v[fits] * dt[todo[fits]])
        grow = ~fits & np.isfinite(v)
        reach[todo[grow]] = 2.0 * v[grow] * dt[todo[grow]]
        todo = todo[grow]
    return out


def advance_along(hill: Hill, theta: float, p: float, alpha: float
                  ) -> Callable[[FloatArray, FloatArray], FloatArray]:
    """(q (n, 2), dt (n,)) -> the points dt after q under the segment's controller, by 16
    classical RK4 steps each: the midpoints the proof splits intervals at (the intervals are
    fractions of one of the simulator's integrator steps, so this is far finer than it)."""
    def advance(q: FloatArray, dt: FloatArray) -> FloatArray:
        z = np.array(q, dtype=float)
        h = (np.asarray(dt, dtype=float) / ADVANCE_STEPS)[:, None]
        for _ in range(ADVANCE_STEPS):
            k1 = power_field(hill, z, theta, p, alpha)
            k2 = power_field(hill, z + 0.5 * h * k1, theta, p, alpha)
            k3 = power_field(hill, z + 0.5 * h * k2, theta, p, alpha)
            k4 = power_field(hill, z + h * k3, theta, p, alpha)
            z = z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return z

    return advance


def prove_segment(hill: Hill, t: FloatArray, q: FloatArray, theta: float, p: float,
                  alpha: float,
                  advance: Callable[[FloatArray, FloatArray], FloatArray] | None = None
                  ) -> SegmentProof:
    """Prove D_m < 0 along one segment's nominal path (module docstring). ``t`` (T,) and
    ``q`` (T, 2): the integrator's accepted steps; ``advance(q, dt)``: the path dt after each
    q (default ``advance_along``). Every interval of a level is bounded and split at once."""
    advance = advance or advance_along(hill, theta, p, alpha)
    d = _dm(hill, q, theta, p, alpha)
    worst = float(np.max(d))
    if not worst < 0.0:
        return SegmentProof(REFUTED, worst, math.nan, 0)
    keep = t[1:] > t[:-1]
    ta, tb = t[:-1][keep], t[1:][keep]
    qa, qb, da, db = q[:-1][keep], q[1:][keep], d[:-1][keep], d[1:][keep]
    tried, max_bound = 0, -math.inf
    for _depth in range(MAX_DEPTH + 1):
        if ta.size == 0:
            return SegmentProof(PROVEN, worst, max_bound, tried)
        tried += ta.size
        bound = _interval_bounds(hill, qa, qb, da, db, tb - ta, p, alpha)
        done = bound < 0.0
        if done.any():
            max_bound = max(max_bound, float(np.max(bound[done])))
        left = ~done
        ta, tb, qa, qb, da, db = ta[left], tb[left], qa[left], qb[left], da[left], db[left]
        if ta.size == 0:
            return SegmentProof(PROVEN, worst, max_bound, tried)
        if tried + 2 * ta.size > MAX_INTERVALS or _depth == MAX_DEPTH:
            return SegmentProof(NOT_PROVEN, worst, float(np.max(bound[left])), tried)
        tm = 0.5 * (ta + tb)
        qm = advance(qa, tm - ta)
        dm = _dm(hill, qm, theta, p, alpha)
        worst = max(worst, float(np.max(dm)))
        if not worst < 0.0:
            return SegmentProof(REFUTED, worst, math.nan, tried)
        ta, tb = np.concatenate([ta, tm]), np.concatenate([tm, tb])
        qa, qb = np.concatenate([qa, qm]), np.concatenate([qm, qb])
        da, db = np.concatenate([da, dm]), np.concatenate([dm, db])
    return SegmentProof(NOT_PROVEN, worst, math.nan, tried)


def proof_meta(sim: Any) -> dict[str, Any]:
    """What a plan's ``meta["path_contraction"]`` holds: the proof's status, the largest
    sampled D_m and the largest proven bound between samples (1 / s), from a simulation."""
    return {"status": sim.path_contraction, "max_sampled_D_m": json_number(sim.path_max_D_m),
            "max_bound_D_m": json_number(sim.path_D_m_bound),
            "method": "convnav.pathcheck (Lipschitz bound, refined)"}
