"""SciPy SLSQP with exact gradients: the closest analogue of the paper's fmincon SQP.

Objective, gradient, constraints and their Jacobian come from the same CasADi functions as
the IPOPT backend (exact, by AD). SLSQP uses a BFGS approximation of the Hessian, as
fmincon's SQP does.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from convnav.topt.backend import BackendOutput, SolverCache
from convnav.topt.nlp import ToptNlp
from convnav.topt.problem import ToptOptions
from convnav.topt.result import Status

# scipy's SLSQP exit modes -> Status.
_MODES = {0: Status.CONVERGED, 9: Status.ITERATION_LIMIT, 4: Status.INFEASIBLE,
          3: Status.INFEASIBLE}


OBJECTIVE_SCALE = 100.0
FTOL = 1e-10


class _TimeUp(Exception):
    pass


def solve_slsqp(
    cache: SolverCache, nlp: ToptNlp, o: ToptOptions, w0: NDArray[np.float64],
    lbx: NDArray[np.float64],
    ubx: NDArray[np.float64], prm: NDArray[np.float64],
) -> BackendOutput:
    """Minimize ``nlp`` with SciPy's SLSQP from w0 (exact CasADi gradients and Jacobians);
    SLSQP keeps no compiled object, so ``cache`` is not used."""
    eq = nlp.lbg == nlp.ubg
    lo = ~eq & np.isfinite(nlp.lbg)
    hi = ~eq & np.isfinite(nlp.ubg)
    memo: dict[str, Any] = {}  # the last point's constraints, shared by both callbacks

    def g_and_jac(w: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        key = w.tobytes()
        if memo.get("key") != key:
            g, jac = nlp.f_jac_g(w, prm)
            memo.update(key=key, g=np.asarray(g).ravel(), jac=np.asarray(jac.full()))
        return memo["g"], memo["jac"]

    # SLSQP stops on an absolute change of the objective; T-OPT objectives are ~1e-2, so
    # the objective is scaled by OBJECTIVE_SCALE inside this backend (and only here).
    def fun(w: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        f, grad = nlp.f_obj(w, prm)
        return (OBJECTIVE_SCALE * float(np.asarray(f).item()),
                OBJECTIVE_SCALE * np.asarray(grad).ravel())

    constraints = [
        {"type": "eq", "fun": lambda w: g_and_jac(w)[0][eq] - nlp.lbg[eq],
         "jac": lambda w: g_and_jac(w)[1][eq]},
        {"type": "ineq",
         "fun": lambda w: np.concatenate([g_and_jac(w)[0][lo] - nlp.lbg[lo],
                                          nlp.ubg[hi] - g_and_jac(w)[0][hi]]),
         "jac": lambda w: np.vstack([g_and_jac(w)[1][lo], -g_and_jac(w)[1][hi]])},
    ]
    bounds = [(lo_ if np.isfinite(lo_) else None, hi_ if np.isfinite(hi_) else None)
              for lo_, hi_ in zip(lbx.tolist(), ubx.tolist(), strict=True)]
    deadline = time.perf_counter() + o.time_limit
    last_w = [w0.copy()]

    def callback(w: NDArray[np.float64]) -> None:
        last_w.append(np.array(w, copy=True))
        if time.perf_counter() > deadline:
            raise _TimeUp

    try:
        res = minimize(fun, w0, jac=True, method="SLSQP", bounds=bounds,
                       constraints=constraints, callback=callback,
                       options={"maxiter": o.max_iter, "ftol": FTOL})
    except _TimeUp:
        return BackendOutput(w=last_w[-1], status=Status.TIME_LIMIT,
                             solver_status="time limit reached", iterations=len(last_w) - 1,
                             stats={})
    status = _MODES.get(int(res.status), Status.FAILED)
    return BackendOutput(w=np.asarray(res.x, dtype=float), status=status,
                         solver_status=f"{res.status}: {res.message}",
                         iterations=int(res.nit), stats={"nfev": int(res.nfev)})
