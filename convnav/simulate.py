"""Kinematic particle simulation of a plan (paper sec. 2.6), with a linearized prediction.

n particles (default 40) start evenly spaced on the circle of radius r around the start,
and the nominal robot starts exactly at the start. All of them follow the plan's segments
under the power controller (6), each feeling the gradient where it actually is. The system
is integrated segment by segment with the adaptive Dormand-Prince 5(4) method, the method
of MATLAB's ode45 (``scipy.integrate.solve_ivp(method="RK45")``), with all particles in
one state vector so that each step is one vectorized field evaluation.

Figures (PLAN_FORMAT.md; the result types are ``convnav.simresult``'s):

* E_a = area(convex hull of the particles at the end) / (pi r^2);
* E_m = max distance of a particle at the end from the nominal end / r;
* goal_reached: the nominal end lies in the goal square;
* stalled: the particles that reached flat ground (``convnav.flat``) and stopped there, with
  where and when (a terminal event of the integrator finds the moment); the nominal robot
  reaching flat ground is a SimulationError naming the point;
* path_length: the nominal's arc length, integrated as one more state, int |f| dt;
* path_max_slope: the largest |grad h| on the nominal path (at the integrator's steps), to
  hold against a DEM's traversable limit (``convnav.flat``);
* path_max_D_m: the largest D_m of the executed nominal path at the plan's own speed
  (each segment's theta, p, alpha), sampled at every accepted integrator step and at
  ``PATH_SAMPLES_PER_STEP - 1`` interior points of each step (``convnav.pathcheck``);
* path_contraction: "proven" when D_m < 0 is proven along the whole path, between the
  samples too (``convnav.pathcheck``: a Lipschitz bound, refined until it is negative),
  "refuted" when a sample is >= 0, "not_proven" when the refinement budget ran out;
  ``path_contracting`` is true only when proven.

Linearized prediction: the state transition matrix Phi of the variational equation
dPhi/dt = (df/dq)(q_nominal(t)) Phi, Phi(0) = I, is integrated alongside. To first order
the circle maps to the ellipse Phi (circle), so det(Phi) predicts E_a and the largest
singular value of Phi predicts E_m. log det(Phi) is integrated as one more state, as
int tr J dt (Liouville's formula), since det of the integrated entries cancels to noise
where Phi is nearly singular (a strongly contracting direction). The particle figures
depart from these where the uncertainty is too large for first order to hold.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from convnav.errors import InvalidParameterError, SimulationError
from convnav.flat import min_slope
from convnav.formulas import rotate
from convnav.hill import Domain, Hill
from convnav.pathcheck import PROVEN, REFUTED, prove_segment, segment_max_dm
from convnav.plan import Plan
from convnav.simresult import (
    ConvergenceLogs,
    LinearizedPrediction,
    SimulationResult,
    Stall,
    Trajectories,
    circle_particles,
    convergence_ratios,
    log_ratio,
)
from convnav.stops import (
    REACH_FRACTION,
    GradientMemo,
    flat_event,
    leave_event,
    point_text,
    reach,
    stop_flat,
    stop_off_map,
)

__all__ = ["ConvergenceLogs", "LinearizedPrediction", "SimulationError", "SimulationResult",
           "Stall", "Trajectories", "circle_particles", "convergence_ratios", "log_ratio",
           "simulate"]

FloatArray = NDArray[np.float64]


SegmentObserver = Callable[[int, FloatArray, FloatArray, FloatArray, FloatArray], None]


def _segment_rhs(
    hill: Hill, npos: int, theta: float, p: float, alpha: float, moving: NDArray[np.bool_],
    memo: GradientMemo | None = None, where: Domain | None = None,
) -> Callable[[float, FloatArray], FloatArray]:
    """The right-hand side for one segment: particle velocities, dPhi/dt, d(arc length)/dt,
    d(log det Phi)/dt.
    Robots where ``moving`` (n + 1,) is False stand still (they stopped on flat ground).
    ``memo`` keeps what the flat-ground and off-map events need from each evaluation
    (``convnav.stops``); ``where`` is the box the robots may reach (default ``reach(hill)``).
    On a grid hill with the compiled evaluator (``convnav.cspline``) the same formulas run in
    C; that right-hand side checks its own output and raises _NotFinite.

    Written for speed (it is called ~700-3000 times per plan): one vectorized gradient call for
    all robots (with the nominal's Hessian in the same pass where the hill offers
    ``gradient_and_hessian``), and scalar arithmetic for the nominal's 2 x 2 Jacobian (the
    same formula as ``controller.normalized_gradient_jacobian``, which the tests compare it
    with).
    """
    c, s = math.cos(theta), math.sin(theta)
    compiled = getattr(hill, "compiled_rhs", None)
    kernel = None
    if compiled is not None:
        box = reach(hill) if where is None else where
        kernel = compiled(moving, (c, s, p, alpha, box.x_min, box.x_max, box.y_min, box.y_max))
    if kernel is not None:  # a grid hill's compiled evaluator: these formulas in C
        def fast(t: float, z: FloatArray) -> FloatArray:
            out, least, gap, finite = kernel(z)
            if not finite:
                raise _NotFinite
            if memo is not None:
                memo.keep(t, z, least=least, gap=gap)
            return out

        fast.checks_finite = True  # type: ignore[attr-defined]
        return fast
    half_p = -0.5 * p
    both = getattr(hill, "gradient_and_hessian", None)
    still = None if moving.all() else ~moving

    def rhs(t: float, z: FloatArray) -> FloatArray:
        pos = z[:npos].reshape(-1, 2)
        if both is not None:
            g, hs_all = both(pos)
            hs = hs_all[0]
        else:
            g = hill.gradient(pos)
            hs = hill.hessian(z[:2])
        if memo is not None:
            memo.keep(t, z, g)
        gx, gy = g[:, 0], g[:, 1]
        sc = alpha * (gx * gx + gy * gy) ** half_p
        if still is not None:
            sc = np.where(still, 0.0, sc)
        out = np.empty(npos + 6)
        out[0:npos:2], out[1:npos:2] = rotate(c, s, sc * gx, sc * gy)
        g0x, g0y = float(gx[0]), float(gy[0])
        nn = g0x * g0x + g0y * g0y
        h00, h01, h11 = float(hs[0, 0]), float(hs[0, 1]), float(hs[1, 1])
        # P = I - p g g^T / |g|^2; J = alpha |g|^-p R(theta) P H.
        k = p / nn
        p00, p01, p11 = 1.0 - k * g0x * g0x, -k * g0x * g0y, 1.0 - k * g0y * g0y
        a00, a01 = p00 * h00 + p01 * h01, p00 * h01 + p01 * h11
        a10, a11 = p01 * h00 + p11 * h01, p01 * h01 + p11 * h11
        sc0 = float(sc[0])
        j00, j10 = rotate(c, s, sc0 * a00, sc0 * a10)
        j01, j11 = rotate(c, s, sc0 * a01, sc0 * a11)
        f00, f01, f10, f11 = z[npos], z[npos + 1], z[npos + 2], z[npos + 3]
        out[npos] = j00 * f00 + j01 * f10
        out[npos + 1] = j00 * f01 + j01 * f11
        out[npos + 2] = j10 * f00 + j11 * f10
        out[npos + 3] = j10 * f01 + j11 * f11
        out[npos + 4] = math.hypot(out[0], out[1])
        out[npos + 5] = j00 + j11  # d(log det Phi)/dt = tr J (Liouville)
        return out

    return rhs


MAX_PARTICLES = 10_000
# r >= 100 atol (1e-8): a particle's offset errs by <= 1% per accepted step of the integrator
RADIUS_OVER_ATOL = 100.0
# Evaluations of the right-hand side a simulation may spend: a smooth plan needs ~15-60 per
# segment (measured: ~660 on the paper hill, ~2900 on the DEM crop, 49 segments), so this
# bound is only met by a plan the integrator cannot follow (e.g. p = -1e6, or a duration of
# 1e12 s on a slow field).
EVALUATION_BUDGET_BASE = 50_000
EVALUATION_BUDGET_PER_SEGMENT = 2_000


class _NotFinite(Exception):
    """A right-hand side that checks its own output found an entry that is not finite."""


def _budgeted(rhs: Callable[[float, FloatArray], FloatArray], left: int,
              segment: int) -> Callable[[float, FloatArray], FloatArray]:
    """``rhs`` that raises SimulationError after ``left`` more evaluations, or at a velocity
    that is not finite (checked here unless ``rhs.checks_finite``: it raises _NotFinite)."""
    count = [0]
    checked = getattr(rhs, "checks_finite", False)

    def f(t: float, z: FloatArray) -> FloatArray:
        count[0] += 1
        if count[0] > left:
            raise SimulationError(
                f"segment {segment}: the integrator's budget of evaluations is spent at "
                f"t = {t:.6g} s (the plan's dynamics are too stiff or too long to follow)")
        try:
            out: FloatArray | None = rhs(t, z)
        except _NotFinite:
            out = None
        if out is None or not (checked or np.isfinite(out).all()):
            raise SimulationError(
                f"segment {segment}: the controller's velocity is not finite at t = {t:.6g} s "
                "(|grad h|^-p overflows, or grad h = 0 where a robot is)")
        return out

    return f


def _last_whole_step(t: FloatArray) -> float | None:
    """The step before an integration's last (which the span's end or an event may have
    cut short); None when it took fewer than two."""
    return float(t[-2] - t[-3]) if t.size >= 3 else None


def simulate(
    plan: Plan,
    hill: Hill | None = None,
    *,
    particles: int = 40,
    radius: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    keep_trajectories: bool = False,
    observer: SegmentObserver | None = None,
    prove: bool = True,
    carry_step: bool = True,
) -> SimulationResult:
    """Run the nominal robot and ``particles`` perturbed copies through the plan.

    ``hill`` defaults to the plan's own (``plan.build_hill()``); ``radius`` to the plan's
    uncertainty radius. ``rtol``/``atol`` are the Dormand-Prince tolerances. ``observer``,
    if given, is called after each segment k with (k, t (T,), nominal (T, 2),
    particles (T, n, 2), phi (T, 2, 2)) at that segment's accepted steps. ``prove``: prove
    D_m < 0 between the nominal's samples where every sample is negative
    (``convnav.pathcheck``; ``path_contraction`` "unchecked" when off). ``carry_step``:
    each integration (a segment, or its rest after a robot stops) starts with the previous
    one's last whole step, which error control shrinks where the new dynamics need it;
    False lets scipy choose every first step afresh, as before 2026-12-22 (about twice the
    evaluations on the paper hill: ``benchmarks/simulate.py``).
    """
    if isinstance(particles, bool) or not isinstance(particles, int) or particles < 3:
        raise InvalidParameterError(f"`particles` must be an integer >= 3, got {particles!r}")
    for name, tol in (("rtol", rtol), ("atol", atol)):
        if not (math.isfinite(tol) and 0.0 < tol < 1.0):
            raise InvalidParameterError(f"`{name}` must be in (0, 1), got {tol!r}")
    r = plan.radius if radius is None else float(radius)
    name, least = ("uncertainty_radius" if radius is None else "radius"), RADIUS_OVER_ATOL * atol
    if not (math.isfinite(r) and r >= least):
        raise InvalidParameterError(f"`{name}` must be a finite number >= {least:g} "
                                    f"({RADIUS_OVER_ATOL:g} x atol, what the integrator "
                                    f"resolves), got {r!r}")
    if particles > MAX_PARTICLES:
        raise InvalidParameterError(
            f"`particles` must be <= {MAX_PARTICLES}, got {particles!r}")
    if hill is None:
        hill = plan.build_hill()
    where = reach(hill)
    n = particles
    start = np.asarray(plan.start, dtype=float)
    starts = circle_particles(start, r, n)
    outside = ~where.contains(starts)
    if outside.any():
        q = starts[int(np.flatnonzero(outside)[0])]
        raise InvalidParameterError(
            f"`uncertainty_radius` {r:g}: the particle circle around the start leaves the "
            f"hill's domain (grown by {REACH_FRACTION:g} of its smaller side) at "
            f"{point_text(q)}")
    budget = EVALUATION_BUDGET_BASE + EVALUATION_BUDGET_PER_SEGMENT * len(plan.segments)
    npos = 2 * (n + 1)
    slope = min_slope(hill)
    moving = np.ones(n + 1, dtype=bool)
    stalls: list[Stall] = []
    flat0 = np.sum(hill.gradient(np.vstack([start, starts])) ** 2, axis=-1) < slope**2
    if flat0[0]:
        raise SimulationError(f"the start {point_text(start)} lies on flat ground "
                              f"(|grad h| < {slope:.3g}, convnav.flat): no slope to follow")
    for idx in np.flatnonzero(flat0).tolist():
        moving[idx] = False
        stalls.append(Stall(idx, 0.0, (float(starts[idx - 1, 0]), float(starts[idx - 1, 1]))))
    y = np.concatenate([start, starts.reshape(-1), np.eye(2).reshape(-1), [0.0, 0.0]])
    seg = plan.segments
    boundaries = [start.copy()]
    record = keep_trajectories or observer is not None
    chunks: list[tuple[FloatArray, NDArray[np.int_], FloatArray]] = []
    if record:
        chunks.append((np.zeros(1), np.zeros(1, dtype=int), y[:, None].copy()))
    nfev = 0
    t0 = 0.0
    path_dm = -math.inf
    steepest = 0.0
    status, bound = PROVEN, -math.inf
    step: float | None = None
    for k in range(len(seg)):
        theta, p, alpha = float(seg.theta[k]), float(seg.p[k]), float(seg.alpha[k])
        t1 = t0 + float(seg.duration[k])
        ts_parts, ys_parts = [np.array([t0])], [y[:, None].copy()]
        tk = t0
        while True:  # until the segment's end; a robot that stops restarts the rest
            memo = GradientMemo()
            rhs = _budgeted(_segment_rhs(hill, npos, theta, p, alpha, moving.copy(), memo,
                                         where), budget - nfev, k)
            events = [leave_event(where, npos, moving.copy(), memo),
                      flat_event(hill, npos, slope, moving.copy(), memo)]
            first = {} if step is None or not tk < t1 else {"first_step": min(step, t1 - tk)}
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                sol = solve_ivp(rhs, (tk, t1), y, method="RK45", rtol=rtol, atol=atol,
                                events=events, **first)
            nfev += int(sol.nfev)
            step = _last_whole_step(sol.t) if carry_step else None
            if sol.status not in (0, 1) or not np.all(np.isfinite(sol.y[:, -1])):
                raise SimulationError(
                    f"integration failed in segment {k} at t = {sol.t[-1]:.6g} s: "
                    f"{sol.message}")
            ts_parts.append(np.asarray(sol.t[1:], dtype=float))
            ys_parts.append(np.asarray(sol.y[:, 1:], dtype=float))
            if sol.status == 0:
                y = sol.y[:, -1]
                break
            which = 0 if sol.t_events[0].size else 1
            tk = float(sol.t_events[which][0])
            y = np.asarray(sol.y_events[which][0], dtype=float)
            ts_parts.append(np.array([tk]))
            ys_parts.append(y[:, None].copy())
            if which == 0:
                stop_off_map(where, y, npos, moving, stalls, k, tk)
            else:
                stop_flat(hill, y, npos, slope, moving, stalls, k, tk)
        ts, ys = np.concatenate(ts_parts), np.concatenate(ys_parts, axis=1)
        boundaries.append(y[:2].copy())
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            seg_dm = segment_max_dm(hill, ts, np.asarray(ys[:2].T), theta, p, alpha)
        path_dm = float(np.max([path_dm, seg_dm]))  # NaN (grad h = 0 on the way) stays NaN
        if prove and path_dm < 0.0:  # every sample so far negative: prove it between them
            proof = prove_segment(hill, ts, np.asarray(ys[:2].T), theta, p, alpha)
            status = proof.status if status == PROVEN else status
            bound = max(bound, proof.max_bound)
        elif not path_dm < 0.0:
            status = REFUTED
        steepest = max(steepest, float(np.max(np.linalg.norm(hill.gradient(ys[:2].T), axis=1))))
        if record:
            chunks.append((ts[1:], np.full(ts.size - 1, k, dtype=int), ys[:, 1:]))
            if observer is not None:
                observer(k, ts[1:], ys[:2, 1:].T.copy(), ys[2:npos, 1:].T.reshape(-1, n, 2),
                         ys[npos:npos + 4, 1:].T.reshape(-1, 2, 2))
        t0 = t1
    end = y[:2].copy()
    ends = y[2:npos].reshape(n, 2).copy()
    phi = y[npos:npos + 4].reshape(2, 2).copy()
    e_a, e_m = convergence_ratios(end, ends, r)
    traj = None
    if keep_trajectories:
        ys = np.concatenate([c[2] for c in chunks], axis=1)
        traj = Trajectories(
            time=np.concatenate([c[0] for c in chunks]),
            segment=np.concatenate([c[1] for c in chunks]),
            nominal=ys[:2].T.copy(),
            particles=ys[2:npos].T.reshape(-1, n, 2),
            phi=ys[npos:npos + 4].T.reshape(-1, 2, 2),
        )
    return SimulationResult(
        E_a=e_a,
        E_m=e_m,
        goal_reached=bool(plan.goal_reached(end)),
        end=end,
        boundaries=np.array(boundaries),
        particle_starts=starts,
        particle_ends=ends,
        radius=r,
        path_length=float(y[npos + 4]),
        linearized=LinearizedPrediction(phi, float(y[npos + 5])),
        n_evaluations=nfev,
        trajectories=traj,
        path_max_D_m=path_dm,
        stalled=tuple(stalls),
        path_max_slope=steepest,
        path_contraction=status if prove else "unchecked",
        path_D_m_bound=bound if status == PROVEN and prove else math.nan,
    )
