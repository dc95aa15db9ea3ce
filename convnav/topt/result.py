"""T-OPT's typed result: status, cost terms, violation, iterations, time and the plan."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from convnav.contraction import Certificate
from convnav.plan import Plan


class Status(StrEnum):
    """How a solve ended."""

    CONVERGED = "converged"
    ACCEPTABLE = "acceptable"  # the solver's relaxed ("acceptable") tolerances were met
    # the solver converged to a point of least violation (IPOPT's local infeasibility): a
    # solver's verdict, not a proof; a proof of infeasibility comes as ``certificate``
    INFEASIBLE = "infeasible"
    ITERATION_LIMIT = "iteration_limit"
    TIME_LIMIT = "time_limit"
    FAILED = "failed"
    # the path term on ground that can be flat, stopped before its optimality test: the
    # plan is the solver's best iterate that meets every constraint (``rough.best_iterate``)
    FEASIBLE = "feasible"

    @property
    def converged(self) -> bool:
        """True for the statuses that mean the solver met its optimality test."""
        return self in (Status.CONVERGED, Status.ACCEPTABLE)

    @property
    def usable(self) -> bool:
        """Converged, or a feasible iterate kept (FEASIBLE): a plan, if its violation is
        within FEASIBILITY_TOL."""
        return self.converged or self is Status.FEASIBLE


# Largest constraint violation (bounds, dynamics, divergence constraints) still counted as
# satisfied when a result is called feasible.
FEASIBILITY_TOL = 1e-6


@dataclass(frozen=True)
class ToptResult:
    """Outcome of one T-OPT solve. ``plan`` always holds the final iterate; it is a usable
    plan only when ``feasible`` is True (its ``meta`` records the status either way)."""

    status: Status
    solver_status: str
    backend: str
    objective: float
    terms: dict[str, float]
    max_violation: float
    violations: dict[str, float]
    iterations: int
    solve_time_s: float
    build_time_s: float
    plan: Plan
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    powers: NDArray[np.float64]
    initial_objective: float
    initial_violation: float
    stats: dict[str, Any] = field(default_factory=dict)
    certificate: Certificate | None = None

    @property
    def converged(self) -> bool:
        """The solver reported convergence."""
        return self.status.converged

    @property
    def feasible(self) -> bool:
        """Converged (or a feasible iterate kept, status FEASIBLE), with every constraint
        and bound met to FEASIBILITY_TOL."""
        return self.status.usable and self.max_violation <= FEASIBILITY_TOL


def solve_summary(
    status: Status, solver_status: str, backend: str, objective: float,
    terms: dict[str, float], violations: dict[str, float], iterations: int,
    solve_time_s: float, build_time_s: float, initial_objective: float,
    initial_violation: float, stats: dict[str, Any],
) -> dict[str, Any]:
    """The digest of a solve, JSON-ready."""
    max_violation = max(violations.values())
    return {
        "status": status.value,
        "solver_status": solver_status,
        "backend": backend,
        "feasible": status.usable and max_violation <= FEASIBILITY_TOL,
        "objective": objective,
        "terms": dict(terms),
        "max_violation": max_violation,
        "violations": dict(violations),
        "iterations": iterations,
        "solve_time_s": solve_time_s,
        "build_time_s": build_time_s,
        "initial_objective": initial_objective,
        "initial_violation": initial_violation,
        **({"stats": stats} if stats else {}),
    }


def with_effort(result: ToptResult, before: list[ToptResult]) -> ToptResult:
    """``result`` with the iterations and solve time of the solves before it added, and
    their statuses in ``stats["earlier_solves"]``."""
    return replace(result, iterations=result.iterations + sum(r.iterations for r in before),
                   solve_time_s=result.solve_time_s + sum(r.solve_time_s for r in before),
                   build_time_s=result.build_time_s + sum(r.build_time_s for r in before),
                   stats={**result.stats, "earlier_solves": [
                       {"objective": r.plan.meta["options"]["objective"],
                        "init": r.plan.meta["init"], "status": r.status.value,
                        "iterations": r.iterations, "solve_time_s": r.solve_time_s}
                       for r in before]})
