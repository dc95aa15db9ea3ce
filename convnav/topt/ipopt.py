"""IPOPT through CasADi, the default backend: exact first and second derivatives by AD.

The ``nlpsol`` object is built once per problem shape (and iteration/time limits) and kept
by the ``Topt`` instance; start, goal, bounds and weights change per call without a rebuild.

Every iterate is watched (``BestFeasible``, IPOPT's iteration callback): the one with the
lowest objective among those that meet every constraint and bound to FEASIBILITY_TOL is
handed back beside the final iterate. A solve that stops at its limit on rough terrain has
usually passed through such points (measured on the Jacksboro DEM, m2 pair 0: the cost
phase's 1000 iterations end infeasible, its best feasible iterate came at iteration 155).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from convnav.topt.backend import BackendOutput, SolverCache
from convnav.topt.codegen import compiled_nlpsol
from convnav.topt.nlp import ToptNlp
from convnav.topt.problem import Objective, ToptOptions
from convnav.topt.result import FEASIBILITY_TOL, Status

_STATUS = {
    "Solve_Succeeded": Status.CONVERGED,
    "Solved_To_Acceptable_Level": Status.ACCEPTABLE,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Local_Infeasibility": Status.INFEASIBLE,
    "Restoration_Failed": Status.FAILED,
    "Maximum_Iterations_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_CpuTime_Exceeded": Status.TIME_LIMIT,
    "Maximum_WallTime_Exceeded": Status.TIME_LIMIT,
    "User_Requested_Stop": Status.FAILED,  # stop_when_feasible: the best iterate is the plan
}


OBJECTIVE_SCALE = 100.0
# On ground that can be flat (a slope floor set: grids, DEMs) IPOPT's filter accepts no
# iterate whose constraint violation exceeds this multiple of max(1, the first one's)
# (IPOPT's default: 1e4). The shooting constraints' linearization is poor across a DEM's
# cells: from the default, first steps of 5 map units took the violation from 0.04 to 3.6
# and the solve never recovered (IPOPT's dual infeasibility 1e18). First solves of m1
# (``Topt.solve``, no retry) on 7 pairs of two DEM crops (docs/hills.md): 1 in goal at the
# default and at 100, 5 at 10 and at 1, 7 at 3.
ROUGH_THETA_MAX_FACT = 3.0


def ipopt_options(o: ToptOptions) -> dict[str, Any]:
    """IPOPT's options for these T-OPT options (limits, tolerances, printing off)."""
    opts: dict[str, Any] = {
        "print_time": False,
        "error_on_fail": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": o.max_iter,
        "ipopt.max_wall_time": o.time_limit,
        "ipopt.tol": 1e-8,
        "ipopt.constr_viol_tol": 1e-9,
        "ipopt.mu_strategy": "adaptive",
        # T-OPT objectives are ~1e-2 at the default grid; unscaled, the bound multipliers are
        # so small that IPOPT stops ~1e-4 inside active bounds (complementarity mu / z).
        "ipopt.obj_scaling_factor": OBJECTIVE_SCALE,
    }
    if o.min_slope:
        opts["ipopt.theta_max_fact"] = ROUGH_THETA_MAX_FACT
    return opts


class BestFeasible(ca.Callback):
    """IPOPT's iteration callback: keeps the lowest-objective iterate that meets every
    constraint and bound to FEASIBILITY_TOL (``reset`` before each solve), and with ``stop``
    ends the solve there (IPOPT's User_Requested_Stop)."""

    def __init__(self, nx: int, ng: int) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.reset(np.zeros(nx), np.zeros(nx), np.zeros(ng), np.zeros(ng))
        self.construct("best_feasible", {})

    def reset(self, lbx: NDArray[np.float64], ubx: NDArray[np.float64],
              lbg: NDArray[np.float64], ubg: NDArray[np.float64], stop: bool = False) -> None:
        """Clear the record and take this solve's bounds and whether to stop at a feasible
        iterate."""
        self.bounds, self.stop = (lbx, ubx, lbg, ubg), stop
        self.best: NDArray[np.float64] | None = None
        self.best_f = np.inf
        self.best_iteration = -1
        self.count = 0

    def get_n_in(self) -> int:
        """CasADi's callback protocol: the inputs are nlpsol's outputs."""
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        """One (ignored) output."""
        return 1

    def get_name_in(self, i: int) -> str:
        """nlpsol's output names."""
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        """The output's name."""
        return "ret"

    def get_sparsity_in(self, i: int) -> Any:
        """Dense x, f, g and multipliers; empty for p."""
        size = {"f": 1, "x": self.nx, "lam_x": self.nx, "g": self.ng, "lam_g": self.ng}
        n = size.get(str(ca.nlpsol_out(i)), 0)
        return ca.Sparsity.dense(n) if n else ca.Sparsity(0, 0)

    def eval(self, arg: Sequence[ca.DM]) -> list[int]:
        """Record the iterate if it is feasible and the best so far."""
        x = np.asarray(arg[0], dtype=float).ravel()
        f = float(arg[1])
        g = np.asarray(arg[2], dtype=float).ravel()
        lbx, ubx, lbg, ubg = self.bounds
        over = max(np.max(np.maximum(g - ubg, 0.0) + np.maximum(lbg - g, 0.0), initial=0.0),
                   np.max(np.maximum(x - ubx, 0.0) + np.maximum(lbx - x, 0.0), initial=0.0))
        if over <= FEASIBILITY_TOL and np.isfinite(f) and f < self.best_f:
            self.best, self.best_f, self.best_iteration = x.copy(), f, self.count
        self.count += 1
        return [1 if self.stop and self.best is not None else 0]


def ipopt_solver(cache: SolverCache, nlp: ToptNlp, o: ToptOptions
                 ) -> tuple[tuple[Any, BestFeasible], float]:
    """The nlpsol object for ``nlp`` under ``o``'s limits and its iterate watch, from
    ``cache`` or built now, and the seconds spent building it (0 when cached; 0.2-0.8 s
    for m8's NLPs on the Jacksboro crop, whose by-cell derivatives the NLP carries)."""
    key = ("ipopt", *o.shape_key, o.max_iter, o.time_limit)
    where = cache.codegen_dir

    def build() -> Any:
        watch = BestFeasible(nlp.nw, nlp.lbg.size)
        opts = {**ipopt_options(o), "iteration_callback": watch, **(nlp.derivatives or {})}
        if where is None or nlp.derivatives is not None:  # by cell: interpreted only
            return ca.nlpsol("topt", "ipopt", nlp.nlp, opts), watch
        return compiled_nlpsol("topt", nlp.nlp, opts, where), watch

    return cache.cached_solver(key, build)


def solve_ipopt(
    cache: SolverCache, nlp: ToptNlp, o: ToptOptions, w0: NDArray[np.float64],
    lbx: NDArray[np.float64],
    ubx: NDArray[np.float64], prm: NDArray[np.float64],
) -> BackendOutput:
    """Minimize ``nlp`` with IPOPT from w0; the nlpsol object is cached per shape and limits."""
    (solver, watch), build_time = ipopt_solver(cache, nlp, o)
    watch.reset(lbx, ubx, nlp.lbg, nlp.ubg,
                stop=bool(o.stop_when_feasible) and o.objective is Objective.SHORTEST)
    sol = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg, p=prm)
    stats = solver.stats()
    raw = str(stats.get("return_status", "unknown"))
    return BackendOutput(
        w=np.asarray(sol["x"], dtype=float).ravel(),
        status=_STATUS.get(raw, Status.FAILED),
        solver_status=raw,
        iterations=int(stats.get("iter_count", 0)),
        stats={"t_wall_total": float(stats.get("t_wall_total", 0.0))},
        build_time_s=build_time,
        best_feasible=watch.best,
        best_iteration=watch.best_iteration,
    )
