"""IPOPT through CasADi, the default backend: exact first and second derivatives by AD.

The ``nlpsol`` object is built once per problem shape (and iteration/time limits) and kept
by the ``Topt`` instance; start, goal, bounds and weights change per call without a rebuild.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from convnav.topt.backend import BackendOutput, SolverCache
from convnav.topt.codegen import compiled_nlpsol
from convnav.topt.nlp import ToptNlp
from convnav.topt.problem import ToptOptions
from convnav.topt.result import Status

_STATUS = {
    "Solve_Succeeded": Status.CONVERGED,
    "Solved_To_Acceptable_Level": Status.ACCEPTABLE,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Local_Infeasibility": Status.INFEASIBLE,
    "Restoration_Failed": Status.FAILED,
    "Maximum_Iterations_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_CpuTime_Exceeded": Status.TIME_LIMIT,
    "Maximum_WallTime_Exceeded": Status.TIME_LIMIT,
}


OBJECTIVE_SCALE = 100.0


def ipopt_options(o: ToptOptions) -> dict[str, Any]:
    """IPOPT's options for these T-OPT options (limits, tolerances, printing off)."""
    return {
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


def solve_ipopt(
    cache: SolverCache, nlp: ToptNlp, o: ToptOptions, w0: NDArray[np.float64],
    lbx: NDArray[np.float64],
    ubx: NDArray[np.float64], prm: NDArray[np.float64],
) -> BackendOutput:
    """Minimize ``nlp`` with IPOPT from w0; the nlpsol object is cached per shape and limits."""

    key = ("ipopt", *o.shape_key, o.max_iter, o.time_limit)
    where = cache.codegen_dir

    def build() -> Any:
        if where is None:
            return ca.nlpsol("topt", "ipopt", nlp.nlp, ipopt_options(o))
        return compiled_nlpsol("topt", nlp.nlp, ipopt_options(o), where)

    solver, build_time = cache.cached_solver(key, build)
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
    )
