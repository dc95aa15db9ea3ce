"""What every T-OPT backend takes and returns (the base of ``ipopt``, ``scp``, ``slsqp``).

A backend is a function

    run(cache, nlp, options, w0, lbx, ubx, prm) -> BackendOutput

that minimizes ``nlp`` (a ``ToptNlp``) from w0 within the variable bounds [lbx, ubx] at
the parameters prm. ``cache`` keeps compiled solver objects across solves
(``Topt.cached_solver``); the backend reports the seconds it spent building one in
``build_time_s``, which ``Topt`` keeps out of the solve time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from convnav.topt.nlp import ToptNlp
from convnav.topt.problem import ToptOptions
from convnav.topt.result import Status

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BackendOutput:
    """What a backend hands back: the final iterate and its own account of the solve."""

    w: FloatArray
    status: Status
    solver_status: str
    iterations: int
    stats: dict[str, Any]
    build_time_s: float = 0.0
    # the lowest-objective iterate that met every constraint and bound, where the backend
    # watches its iterates (IPOPT), and its iteration number
    best_feasible: FloatArray | None = None
    best_iteration: int = -1


class SolverCache(Protocol):
    """Where a backend keeps the solver objects it compiles (one per problem shape), and
    where compiled C libraries of them live (None: interpreted, ``convnav.topt.codegen``)."""

    codegen_dir: Path | None

    def cached_solver(
        self, key: tuple[object, ...], build: Callable[[], Any]
    ) -> tuple[Any, float]:
        """The object for ``key``, built with ``build`` on first use, and the seconds
        spent building it in this call (0 when it was cached)."""
        ...


Backend = Callable[[SolverCache, ToptNlp, ToptOptions, FloatArray, FloatArray, FloatArray,
                    FloatArray], BackendOutput]
