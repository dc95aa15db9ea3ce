"""The T-OPT nonlinear program, assembled once per problem shape and reused.

Variable vector w = [z_0, ..., z_{N-1}, s_0, ..., s_{N-2}] with z_i = (x, y, T vx, T vy, p)
and s_i = T times the epigraph slack of max(D_m, -epsilon), where T = (N - 1) dt is the
horizon (see ``convnav.topt.problem`` for the cost, bounds and constraints). The slacks
exist for the convergent objective only.

The end-point objective instead carries Phi_1 .. Phi_{N-1} (4 entries each, column-major),
the state transition matrix after each segment, tied by Phi_{i+1} = J_i Phi_i with J_i the
exact Jacobian of segment i's RK4 map (its controller held fixed): the NLP stays sparse
(each J_i depends on z_i alone), where the product of the J_i written as one expression
made IPOPT ~30x slower. Its cost replaces the divergence terms of (19) by
w_max log sigma_max(Phi_{N-1}) + w_det sum_i log det J_i (= log det Phi), with

    sigma_max^2 = (F + sqrt(F^2 - 4 D^2 + (kappa F)^2)) / 2,   F = |Phi|_F^2, D = det Phi,

the closed form made smooth where the singular values meet (kappa = 1e-4: sigma_max^2 is
over-estimated by at most kappa F / 2 there, and exact to ~1e-12 once they differ).

Scaling. Velocities are ~L / T and divergences ~|v| |H| / |g|, both tiny when dt is large
(at the default dt they are ~1e-3), which leaves IPOPT's tolerances and barrier badly
scaled. The solver therefore works with the velocities times T (~ path length, O(1)) and
with the divergence constraints multiplied by T (trace forms) and T^2 (determinant forms),
so every quantity it sees is O(1). This is a change of units only: the feasible set and the
minimizer are the same, and the objective is the paper's, unscaled.

Parameters (changeable per solve without rebuilding): prm = [sigma, nu, gamma, rho,
margin]. Start, goal, map, power bounds and epsilon enter through variable and constraint
bounds, also per solve. The D constraints are written per unit of path length (F / |v|), so
``margin`` is in 1 / plan unit: D <= -margin |v|.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.divergence import divergence_velocity
from convnav.hill import Hill
from convnav.planning import PlanningProblem
from convnav.symbolic import (
    AnyHillFunctions,
    CellHillFunctions,
    segment_field,
    segment_jacobian,
    substeps_with_error,
    sym_entries,
    transition_function,
    velocity_jacobian,
)
from convnav.topt.problem import Guess, Mode, Objective, ToptOptions, Transcription

NZ = 5
SPEED_FLOOR = 1e-9  # plan units / s; keeps |v| smooth at v = 0
TERM_NAMES = ("J_Da", "J_Dm", "J_accel", "J_path")  # endpoint: J_Da, J_Dm are its two logs
SIGMA_SMOOTHING = 1e-4
N_PRM = 7


def log_sigma_max(phi: ca.SX) -> ca.SX:
    """log of the largest singular value of a 2 x 2 matrix, in smoothed closed form."""
    f = ca.sumsqr(phi)
    d = phi[0, 0] * phi[1, 1] - phi[0, 1] * phi[1, 0]
    disc = ca.sqrt(f * f - 4.0 * d * d + (SIGMA_SMOOTHING * f) ** 2)
    return 0.5 * ca.log(0.5 * (f + disc))


@dataclass(frozen=True)
class ConstraintBlock:
    """A named slice of the constraint vector g, for reporting."""

    name: str
    start: int
    stop: int


class ToptNlp:
    """Symbolic NLP of one problem shape, with CasADi functions for every backend."""

    def __init__(self, hill_funs: AnyHillFunctions | tuple[CellHillFunctions, ...],
                 options: ToptOptions) -> None:
        n = options.grid.n
        dt = options.grid.dt
        k = n - 1
        self.n = n
        self.shape_key = options.shape_key
        self.has_slack = options.objective is Objective.CONVERGENT
        self.has_phi = options.objective is Objective.ENDPOINT
        self.phi_start = NZ * n + (k if self.has_slack else 0)
        nw = self.phi_start + (4 * k if self.has_phi else 0)
        self.nw = nw
        w = ca.SX.sym("w", nw)
        prm = ca.SX.sym("prm", N_PRM)
        sigma, nu, gamma, rho, margin, w_max, w_det = (prm[i] for i in range(N_PRM))
        horizon = options.grid.horizon
        self.horizon = horizon
        z = ca.reshape(w[: NZ * n], NZ, n)  # column i is z_i
        q, v, p = z[0:2, :], z[2:4, :] / horizon, z[4, :]
        s = w[NZ * n:self.phi_start] / horizon if self.has_slack else None
        t1, t2 = horizon, horizon**2

        def build(hill_funs: AnyHillFunctions) -> tuple[Any, ...]:
            """Every expression of the NLP, with the hill evaluated by ``hill_funs``."""
            g_parts: list[ca.SX] = []
            lbg: list[NDArray[np.float64]] = []
            ubg: list[NDArray[np.float64]] = []
            blocks: list[ConstraintBlock] = []
            offset = 0

            def add(name: str, expr: ca.SX, lo: float, hi: float) -> None:
                nonlocal offset
                size = expr.numel()
                g_parts.append(ca.vec(expr))
                lbg.append(np.full(size, lo))
                ubg.append(np.full(size, hi))
                blocks.append(ConstraintBlock(name, offset, offset + size))
                offset += size

            # Dynamics: the executed flow (exact) or the paper's Euler step (20).
            nxt, errs = [], []
            inner: list[list[ca.SX]] = []  # RK4 substep states inside each segment (exact)
            for i in range(k):
                if options.transcription is Transcription.EXACT:
                    pts, err = substeps_with_error(hill_funs, q[:, i], v[:, i], p[i], dt,
                                                   options.rk4_substeps)
                    nxt.append(q[:, i + 1] - pts[-1])
                    inner.append(pts[:-1])
                    errs.append(err)
                else:
                    nxt.append(q[:, i + 1] - q[:, i] - v[:, i] * dt)
                    inner.append([])
            add("dynamics", ca.horzcat(*nxt), 0.0, 0.0)
            if options.step_error and errs:  # the shooting's own error, bounded per segment
                add("step_error", ca.vertcat(*[e / options.step_error**2 for e in errs]),
                    -np.inf, 1.0)
            ceiling = options.max_slope or 0.0
            steep = 0.0 < ceiling < np.inf
            if options.min_slope or steep:
                # off flat ground (convnav.flat): |grad h| >= min_slope at every waypoint and RK4
                # substep state, as log(|grad h|^2 / min_slope^2) >= 0 (rows of O(1) where the
                # slope is far from the floor, as on the paper hill's grid, where it is inactive);
                # and off steep ground: log(max_slope^2 / |grad h|^2) >= 0
                pts_all = [q[:, i] for i in range(n)] + [z for st in inner for z in st]
                slopes = ca.vertcat(*[ca.sumsqr(hill_funs.grad(z)) for z in pts_all])
                if options.min_slope:
                    add("slope", ca.log(slopes / options.min_slope**2), 0.0, np.inf)
                if steep:
                    add("steep", ca.log(ceiling**2 / slopes), 0.0, np.inf)

            da_terms, e1, e2, m1, m2 = [], [], [], [], []
            for i in range(k):
                a, b, c = sym_entries(velocity_jacobian(hill_funs, q[:, i], v[:, i], p[i]))
                da_terms.append(0.5 * (a + b))
                if s is not None:
                    e1.append(t1 * (2.0 * s[i] - a - b))
                    e2.append(t2 * ((s[i] - a) * (s[i] - b) - c * c))
                if options.mode is not Mode.NONE:
                    # Per unit of path length: F / |v| has O(1) entries whatever the speed,
                    # and D <= -margin |v| keeps a fixed contraction rate per unit length.
                    speed = ca.sqrt(ca.sumsqr(v[:, i]) + SPEED_FLOOR**2)
                    an, bn, cn = a / speed, b / speed, c / speed
                    if options.mode is Mode.DM:
                        m1.append(an + bn + 2.0 * margin)
                        m2.append((an + margin) * (bn + margin) - cn * cn)
                    else:
                        m1.append(0.5 * (an + bn) + margin)
            inf = np.inf
            if s is not None:
                add("epigraph_trace", ca.vertcat(*e1), 0.0, inf)
                add("epigraph_det", ca.vertcat(*e2), 0.0, inf)
            if options.path_wise:
                # D_m < 0 inside every segment too, under that segment's own controller: at
                # its RK4 substep states and at its end q_{i+1} (a segment that crosses a
                # zero-curvature curve breaks it at its end, whatever happens at waypoints).
                for i in range(k):
                    m = segment_field(hill_funs, q[:, i], v[:, i], p[i])
                    for z in [*inner[i], q[:, i + 1]]:
                        w_z, speed = segment_jacobian(hill_funs, m, z, p[i])
                        a, b, c = sym_entries(w_z)
                        speed = ca.sqrt(speed**2 + SPEED_FLOOR**2)
                        an, bn, cn = a / speed, b / speed, c / speed
                        m1.append(an + bn + 2.0 * margin)
                        m2.append((an + margin) * (bn + margin) - cn * cn)
            if options.mode is Mode.DM:
                add("dm_trace", ca.vertcat(*m1), -inf, 0.0)
                add("dm_det", ca.vertcat(*m2), 0.0, inf)
            elif options.mode is Mode.DA:
                add("da", ca.vertcat(*m1), -inf, 0.0)

            jacs: list[ca.SX] = []
            if self.has_phi:
                transition = transition_function(hill_funs, dt, options.rk4_substeps)
                phis = [ca.reshape(w[self.phi_start + 4 * i:self.phi_start + 4 * i + 4], 2, 2)
                        for i in range(k)]  # phis[i] = Phi after segment i
                prev = ca.SX.eye(2)
                chain = []
                for i in range(k):
                    jac = transition(q[:, i], segment_field(hill_funs, q[:, i], v[:, i], p[i]),
                                     p[i])
                    jacs.append(jac)
                    chain.append(ca.vec(phis[i] - jac @ prev))
                    prev = phis[i]
                add("variational", ca.vertcat(*chain), 0.0, 0.0)

            dv = v[:, 1:] - v[:, :-1]
            j_accel = gamma * ca.sumsqr(dv) / k
            j_path = rho * ca.sumsqr(v[:, :-1]) / k
            if self.has_phi:
                log_det = ca.sum1(ca.vertcat(*[ca.log(ca.det(j)) for j in jacs]))
                j_da = w_det * log_det
                j_dm = w_max * log_sigma_max(phis[-1])
                f = j_da + j_dm + j_accel + j_path
            elif options.objective is Objective.CONVERGENT:
                j_da = sigma * ca.sum1(ca.vertcat(*da_terms)) / k
                assert s is not None
                j_dm = nu * ca.sum1(s) / k
                f = j_da + j_dm + j_accel + j_path
            else:
                j_da = ca.SX(0.0)
                j_dm = ca.SX(0.0)
                j_accel = ca.SX(0.0)
                f = j_path
            terms = ca.vertcat(j_da, j_dm, j_accel, j_path)
            gvec = ca.vertcat(*g_parts)
            return f, gvec, terms, da_terms, jacs, lbg, ubg, blocks

        # a grid hill by cell (``CellHillFunctions``): derivatives of the symbolic form,
        # evaluated at the lookups' records; IPOPT gets them as its derivative functions
        # (``derivatives``) instead of differentiating the lookups
        self.derivatives: dict[str, ca.Function] | None = None
        self._lagrangian: tuple[ca.SX, ca.SX, ca.SX] | None = None
        cells = hill_funs if isinstance(hill_funs, tuple) else None
        f, gvec, terms, da_terms, jacs, lbg, ubg, blocks = build(
            cells[0] if cells else hill_funs)  # type: ignore[arg-type]
        grad_f, jac_g = ca.gradient(f, w), ca.jacobian(gvec, w)
        da = ca.vertcat(*da_terms)
        trans = ca.horzcat(*[ca.vec(j) for j in jacs]) if self.has_phi else ca.SX(0, 1)
        if cells:
            build(cells[1])  # the same expressions, for the records in the same order
            lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", gvec.numel())
            upper = ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, gvec), w)[0])
            self._lagrangian = (upper, lam_f, lam_g)
            records = ca.Function("records", [w], [ca.vertcat(*cells[1].records)])
            sym = ca.vertcat(*cells[0].symbols)
            wm, pm = ca.MX.sym("w", nw), ca.MX.sym("prm", N_PRM)
            lfm, lgm = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", gvec.numel())
            at = records(wm)

            def by_cell(name: str, outs: list[ca.SX], lam: bool = False) -> ca.Function:
                extra, extra_mx = ([lam_f, lam_g], [lfm, lgm]) if lam else ([], [])
                inner = ca.Function(f"{name}_by_cell", [w, prm, sym, *extra], outs)
                return ca.Function(name, [wm, pm, *extra_mx],
                                   inner.call([wm, pm, at, *extra_mx]))

            self.derivatives = {"grad_f": by_cell("grad_f", [f, grad_f]),
                                "jac_g": by_cell("jac_g", [gvec, jac_g]),
                                "hess_lag": by_cell("hess_lag", [upper], lam=True)}
            self._by_cell = by_cell
        self.lbg = np.concatenate(lbg)
        self.ubg = np.concatenate(ubg)
        self.blocks = tuple(blocks)
        d = self.derivatives
        if d is None:
            self.nlp = {"x": w, "p": prm, "f": f, "g": gvec}
            self.f_terms = ca.Function("terms", [w, prm], [terms])
            self.f_obj = ca.Function("obj", [w, prm], [f, grad_f])
            self.f_g = ca.Function("g", [w, prm], [gvec])
            self.f_jac_g = ca.Function("jac_g", [w, prm], [gvec, jac_g])
            self.f_da = ca.Function("da", [w], [da])
        else:
            f_mx, g_mx = by_cell("fg", [f, gvec]).call([wm, pm])
            self.nlp = {"x": wm, "p": pm, "f": f_mx, "g": g_mx}
            self.f_terms = by_cell("terms", [terms])
            self.f_obj, self.f_jac_g = d["grad_f"], d["jac_g"]
            self.f_g = by_cell("g", [gvec])
            da_p = by_cell("da", [da])
            self.f_da = ca.Function("da", [wm], da_p.call([wm, ca.DM.zeros(N_PRM)]))
        self.f_transitions = (ca.Function("transitions", [w], [trans])
                              if self.has_phi else None)
        self._hess_lagrangian: ca.Function | None = None
        rows, cols = jac_g.sparsity().get_triplet()
        self.jac_pattern = (np.asarray(rows, dtype=int), np.asarray(cols, dtype=int))

    def waypoint_blocks(self) -> list[NDArray[np.int_]]:
        """Indices of w that belong to each waypoint: z_i, and s_i where it exists."""
        out = []
        for i in range(self.n):
            idx = list(range(NZ * i, NZ * i + NZ))
            if self.has_slack and i < self.n - 1:
                idx.append(NZ * self.n + i)
            if self.has_phi and i > 0:  # Phi after segment i - 1
                idx.extend(range(self.phi_start + 4 * (i - 1), self.phi_start + 4 * i))
            out.append(np.asarray(idx, dtype=int))
        return out

    @property
    def hess_lagrangian(self) -> ca.Function:
        """(w, prm, lambda) -> Hessian of f + lambda^T g with respect to w (built on use)."""
        if self._hess_lagrangian is None:
            w, prm, f, g = (self.nlp[k] for k in ("x", "p", "f", "g"))
            if self.derivatives is not None:  # by cell: lambda_f = 1, both triangles
                lam = ca.MX.sym("lam", g.numel())
                upper = self.derivatives["hess_lag"].call([w, prm, 1.0, lam])[0]
                hess = upper + ca.tril(upper.T, False)
            else:
                lam = ca.SX.sym("lam", g.numel())  # type: ignore[assignment]
                hess = ca.hessian(f + ca.dot(lam, g), w)[0]
            self._hess_lagrangian = ca.Function("hess_l", [w, prm, lam], [hess])
        return self._hess_lagrangian

    # -- per-solve inputs ------------------------------------------------------------
    def parameters(self, options: ToptOptions) -> NDArray[np.float64]:
        """prm for these options (weights and margin)."""
        wt = options.weights
        return np.array([wt.sigma, wt.nu, wt.gamma, wt.rho, options.margin, wt.endpoint_max,
                         wt.endpoint_det])

    def bounds(
        self, problem: PlanningProblem, options: ToptOptions
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Variable bounds (21) for this problem (start, goal, eta) and options (p bounds,
        epsilon)."""
        o = options
        n = self.n
        d = problem.hill.domain
        # Velocities are stored times the horizon T; each component of the displacement
        # per segment, v dt, is bounded by max_step so that the RK4 shooting stays exact.
        u_max = o.max_step * (n - 1)
        lo = np.tile([d.x_min, d.y_min, -u_max, -u_max, o.p_bounds[0]], n)
        hi = np.tile([d.x_max, d.y_max, u_max, u_max, o.p_bounds[1]], n)
        st, gl = problem.start, problem.goal
        lo[0:2] = hi[0:2] = st
        half = problem.goal_half_width - o.goal_tolerance
        last = NZ * (n - 1)
        lo[last:last + 2] = np.maximum(gl - half, [d.x_min, d.y_min])
        hi[last:last + 2] = np.minimum(gl + half, [d.x_max, d.y_max])
        if self.has_slack:
            lo = np.concatenate([lo, np.full(n - 1, -o.weights.epsilon * self.horizon)])
            hi = np.concatenate([hi, np.full(n - 1, np.inf)])
        if self.has_phi:
            lo = np.concatenate([lo, np.full(4 * (n - 1), -np.inf)])
            hi = np.concatenate([hi, np.full(4 * (n - 1), np.inf)])
        return lo, hi

    def pack(self, hill: Hill, guess: Guess, options: ToptOptions) -> NDArray[np.float64]:
        """w from a guess; the slacks start at max(D_m, -epsilon), feasible for them."""
        z = np.column_stack([guess.positions, guess.velocities * self.horizon, guess.powers])
        w = np.asarray(z.reshape(-1), dtype=float)
        if self.has_slack:
            dm = divergence_velocity(
                hill, guess.positions[:-1], guess.velocities[:-1], guess.powers[:-1]
            ).maximum
            s = np.maximum(dm, -options.weights.epsilon)
            w = np.concatenate([w, s * self.horizon])
        if self.has_phi:
            w = np.concatenate([w, self.transitions_chain(w)])
        return w

    def transitions_chain(self, w: ArrayLike) -> NDArray[np.float64]:
        """The Phi variables consistent with the waypoints in w: the running products of
        the segment transitions J_i, column-major, (4 (N - 1),)."""
        assert self.f_transitions is not None
        head = np.asarray(w, dtype=float)[: self.phi_start]  # the J_i depend on z alone
        jac = np.asarray(self.f_transitions(np.pad(head, (0, self.nw - head.size))),
                         dtype=float)
        out, phi = [], np.eye(2)
        for i in range(jac.shape[1]):
            phi = jac[:, i].reshape(2, 2, order="F") @ phi
            out.append(phi.reshape(-1, order="F"))
        return np.concatenate(out)

    def end_transition(self, w: ArrayLike) -> NDArray[np.float64]:
        """Phi after the last segment (2, 2), as the NLP's variables hold it."""
        last = np.asarray(w, dtype=float)[self.nw - 4:self.nw]
        return last.reshape(2, 2, order="F")

    def unpack(self, w: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        """(positions (N, 2), velocities (N, 2), powers (N,)) from w."""
        z = np.asarray(w, dtype=float)[: NZ * self.n].reshape(self.n, NZ)
        return z[:, 0:2].copy(), z[:, 2:4] / self.horizon, z[:, 4].copy()


def violation_report(
    nlp: ToptNlp, w: NDArray[np.float64], lbx: NDArray[np.float64],
    ubx: NDArray[np.float64], prm: NDArray[np.float64],
) -> dict[str, float]:
    """Largest violation of each constraint block and of the bounds, at w."""
    g = np.asarray(nlp.f_g(w, prm)).ravel()
    with np.errstate(invalid="ignore"):  # inf - inf where g is inf on a one-sided bound
        over = np.maximum(g - nlp.ubg, 0.0) + np.maximum(nlp.lbg - g, 0.0)
    over = np.where(np.isfinite(g), over, np.inf)  # a constraint that is not a number fails
    out = {b.name: float(np.max(over[b.start:b.stop], initial=0.0)) for b in nlp.blocks}
    bound = np.maximum(w - ubx, 0.0) + np.maximum(lbx - w, 0.0)
    out["bounds"] = float(np.max(bound, initial=0.0))
    return out
