"""Sequential convex programming with cvxpy: an SQP in convex subproblems.

Each iteration linearizes the constraints at the current iterate w_k and solves the convex
QP (Clarabel)

    min_{d, e}  grad f(w_k)^T d + 1/2 d^T B d + mu 1^T e
    s.t.        lbg - e <= g(w_k) + J(w_k) d <= ubg + e,   e >= 0,
                lbx <= w_k + d <= ubx,   |d_j| <= Delta scale_j,

where B = L^T L is the Hessian of the Lagrangian shifted by tau I just enough to be positive
definite (so the subproblem is convex; its banded Cholesky factor L is a sparse cvxpy
Parameter), e are elastic slacks that keep it feasible (an exact l1
penalty, weight mu), and Delta is a trust region. A step is accepted when the l1 merit
f + mu |violation|_1 decreases by at least 1% of what the model predicted; Delta grows
after good steps and shrinks after poor ones. All problem data are cvxpy Parameters, so
the QP is canonicalized once per problem shape and reused.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from convnav.topt.backend import BackendOutput, SolverCache
from convnav.topt.nlp import ToptNlp
from convnav.topt.problem import ToptOptions
from convnav.topt.result import Status

BIG = 1e6  # stands in for an infinite bound inside the QP
TOL_STEP = 1e-9
TOL_VIOLATION = 1e-9
MU_START = 1e-3  # l1 penalty weight; raised to twice the largest multiplier as needed


class _Subproblem:
    """The parametrized convex QP of one problem shape (sparse parameters throughout)."""

    def __init__(self, nlp: ToptNlp) -> None:
        n, m = nlp.nw, nlp.lbg.size
        # Order the variables waypoint by waypoint: the Lagrangian's Hessian is then banded
        # and so is its Cholesky factor, whose sparsity pattern is fixed per shape.
        self.perm = np.concatenate(nlp.waypoint_blocks())
        bw = max(b.size for b in nlp.waypoint_blocks()) * 2
        r, c = np.nonzero(np.triu(np.ones((n, n))) - np.triu(np.ones((n, n)), bw + 1))
        self.band = (r, c)
        self.pattern = (self.perm[r], self.perm[c])
        self.d = cp.Variable(n)
        self.e = cp.Variable(m, nonneg=True)
        self.grad = cp.Parameter(n)
        self.chol = cp.Parameter((n, n), sparsity=self.pattern)
        self.g0 = cp.Parameter(m)
        self.jac = cp.Parameter((m, n), sparsity=nlp.jac_pattern)
        self.lo = cp.Parameter(n)
        self.hi = cp.Parameter(n)
        self.radius = cp.Parameter(n, nonneg=True)
        self.mu = cp.Parameter(nonneg=True)
        lin = self.g0 + self.jac @ self.d
        lbg = np.where(np.isfinite(nlp.lbg), nlp.lbg, -BIG)
        ubg = np.where(np.isfinite(nlp.ubg), nlp.ubg, BIG)
        self.c_lo = lin >= lbg - self.e
        self.c_hi = lin <= ubg + self.e
        cons = [self.c_lo, self.c_hi, self.d >= self.lo, self.d <= self.hi,
                cp.abs(self.d) <= self.radius]
        obj = self.grad @ self.d + 0.5 * cp.sum_squares(self.chol @ self.d) \
            + self.mu * cp.sum(self.e)
        self.problem = cp.Problem(cp.Minimize(obj), cons)

    def set_curvature(self, hess: NDArray[np.float64]) -> NDArray[np.float64]:
        """Load a factor L (L^T L = hess + tau I, tau making it positive definite) and return
        the convexified Hessian."""
        n = hess.shape[0]
        h = 0.5 * (hess + hess.T)
        lam_min = float(np.linalg.eigvalsh(h)[0])
        top = max(1e-12, float(np.max(np.abs(np.diag(h)))))
        tau = max(0.0, -lam_min) + 1e-8 * top
        hp = h[np.ix_(self.perm, self.perm)] + tau * np.eye(n)
        upper = np.linalg.cholesky(hp).T  # hp = upper^T upper, banded
        r, c = self.band
        self.chol.value_sparse = sp.coo_array((upper[r, c], self.pattern), shape=(n, n))
        return h + tau * np.eye(n)


def _correct(
    nlp: ToptNlp, prm: NDArray[np.float64], w: NDArray[np.float64], g: NDArray[np.float64],
    lbx: NDArray[np.float64], ubx: NDArray[np.float64],
) -> NDArray[np.float64]:
    """w moved by the least-norm step that zeroes the linearized violated constraints."""
    target = np.clip(g, nlp.lbg, nlp.ubg)
    rows = (nlp.lbg == nlp.ubg) | (target != g)
    if not rows.any():
        return w
    jac = np.asarray(nlp.f_jac_g(w, prm)[1].full())[rows]
    step = np.linalg.lstsq(jac, target[rows] - g[rows], rcond=None)[0]
    return np.asarray(np.clip(w + step, lbx, ubx), dtype=float)


def solve_scp(
    cache: SolverCache, nlp: ToptNlp, o: ToptOptions, w0: NDArray[np.float64],
    lbx: NDArray[np.float64],
    ubx: NDArray[np.float64], prm: NDArray[np.float64],
) -> BackendOutput:
    """Minimize ``nlp`` by sequential convex programming (cvxpy subproblems)."""

    sub, build_time = cache.cached_solver(("scp", *o.shape_key), lambda: _Subproblem(nlp))
    lbg, ubg = nlp.lbg, nlp.ubg
    scale = np.maximum(1.0, np.abs(np.where(np.isfinite(ubx - lbx), ubx - lbx, 1.0)))

    def evaluate(w: NDArray[np.float64]) -> tuple[float, NDArray[np.float64], float]:
        f = float(np.asarray(nlp.f_obj(w, prm)[0]).item())
        g = np.asarray(nlp.f_g(w, prm)).ravel()
        viol = np.maximum(g - ubg, 0.0) + np.maximum(lbg - g, 0.0)
        return f, g, float(np.sum(viol))

    w = np.clip(w0, lbx, ubx)
    f, _, viol = evaluate(w)
    lam = np.zeros(lbg.size)
    mu = MU_START
    delta = 0.1
    status, message = Status.ITERATION_LIMIT, "iteration limit reached"
    deadline = time.perf_counter() + o.time_limit
    it = 0
    iterations = 0
    qp_time = 0.0
    accepted = 0
    inaccurate = 0
    for it in range(1, o.max_iter + 1):
        iterations = it
        if time.perf_counter() > deadline:
            status, message = Status.TIME_LIMIT, "time limit reached"
            break
        _, grad = nlp.f_obj(w, prm)
        gk, jac = nlp.f_jac_g(w, prm)
        sub.grad.value = np.asarray(grad).ravel()
        curvature = sub.set_curvature(np.asarray(nlp.hess_lagrangian(w, prm, lam).full()))
        g0 = np.asarray(gk).ravel()
        sub.g0.value = g0
        jrows, jcols = nlp.jac_pattern
        jac_dense = np.asarray(jac.full())
        sub.jac.value_sparse = sp.coo_array((jac_dense[jrows, jcols], (jrows, jcols)),
                                            shape=jac_dense.shape)
        sub.lo.value = np.where(np.isfinite(lbx), lbx - w, -BIG)
        sub.hi.value = np.where(np.isfinite(ubx), ubx - w, BIG)
        sub.radius.value = delta * scale
        sub.mu.value = mu
        t = time.perf_counter()
        try:
            with warnings.catch_warnings():
                # cvxpy 1.9 reads its own sparse parameters through `.value` inside solve()
                # and warns about it; the values are correct, and the warning is not ours.
                warnings.filterwarnings("ignore", message="Reading from a sparse CVXPY",
                                        category=RuntimeWarning)
                # An inaccurate QP solution is handled below (status optimal_inaccurate is
                # counted in the stats, and the step still has to pass the merit test).
                warnings.filterwarnings("ignore", message="Solution may be inaccurate",
                                        category=UserWarning)
                sub.problem.solve(solver=cp.CLARABEL)
        except cp.error.SolverError as exc:
            status, message = Status.FAILED, f"QP solver error: {exc}"
            break
        qp_time += time.perf_counter() - t
        inaccurate += sub.problem.status == "optimal_inaccurate"
        if sub.problem.status not in ("optimal", "optimal_inaccurate") or sub.d.value is None:
            status, message = Status.FAILED, f"QP status {sub.problem.status}"
            break
        d = np.asarray(sub.d.value, dtype=float)
        lam_new = np.asarray(sub.c_hi.dual_value) - np.asarray(sub.c_lo.dual_value)
        merit = f + mu * viol
        lin = g0 + jac_dense @ d
        lin_viol = float(np.sum(np.maximum(lin - ubg, 0.0) + np.maximum(lbg - lin, 0.0)))
        curv = float(d @ curvature @ d)
        model = f + float(np.asarray(grad).ravel() @ d) + 0.5 * curv + mu * lin_viol
        predicted = merit - model
        step = float(np.max(np.abs(d) / scale))
        if step < TOL_STEP and viol < TOL_VIOLATION:
            status, message = Status.CONVERGED, "step below tolerance, constraints met"
            break
        w_new = np.clip(w + d, lbx, ubx)
        f_new, g_new, viol_new = evaluate(w_new)
        if viol_new > TOL_VIOLATION:
            # Second-order correction: a least-norm step back onto the linearized active
            # constraints at w + d, which removes the constraints' curvature error.
            w_c = _correct(nlp, prm, w_new, g_new, lbx, ubx)
            f_c, g_c, viol_c = evaluate(w_c)
            if f_c + mu * viol_c < f_new + mu * viol_new:
                w_new, f_new, g_new, viol_new = w_c, f_c, g_c, viol_c
        actual = merit - (f_new + mu * viol_new)
        ratio = actual / predicted if predicted > 0 else (1.0 if actual >= 0 else -1.0)
        if ratio >= 0.01:
            w, f, viol = w_new, f_new, viol_new
            lam = lam_new
            accepted += 1
            if ratio > 0.75 and step > 0.9 * delta:
                delta = min(2.0 * delta, 1.0)
        else:
            delta *= 0.25
        if ratio < 0.25:
            delta *= 0.5
        mu = max(mu, 2.0 * float(np.max(np.abs(lam_new), initial=0.0)))
        if delta < 1e-12:
            # A collapsed trust region is a stall, not a proof of optimality.
            status = Status.FAILED
            message = ("stalled: trust region collapsed at a feasible point" if viol < TOL_VIOLATION
                       else "stalled: trust region collapsed while infeasible")
            break
    stats: dict[str, Any] = {"accepted_steps": accepted, "inaccurate_qps": inaccurate,
                             "qp_time_s": qp_time,
                             "trust_radius": delta, "penalty": mu}
    return BackendOutput(w=w, status=status, solver_status=message, iterations=iterations,
                         stats=stats, build_time_s=build_time)
