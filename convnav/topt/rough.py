"""T-OPT on rough terrain: finer shooting where the executed robot leaves the optimized path.

After a solve on ground that can be flat, ``convnav.topt.reshoot`` re-aims every segment so
that the executed robot passes through the waypoints. Where it cannot (the accurate flow of
a segment crosses flat ground or a critical point between the RK4 substeps that the NLP
checked), the problem is solved again from that solution with twice the RK4 substeps, up to
MAX_RK4_SUBSTEPS and within what is left of the time limit; a plan still not followed is
reported as failed, with the segment named.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

from convnav.topt.problem import Guess, ToptOptions
from convnav.topt.result import Status, ToptResult, with_effort

MAX_RK4_SUBSTEPS = 8
REFINE_MIN_TIME = 5.0  # s: a further solve starts only with this much of the limit left


def time_left(limit: float, used: float) -> float:
    """What is left of ``limit`` after ``used`` seconds, in whole REFINE_MIN_TIME steps (so
    that few solver objects, which are cached per limit, are built), at least one step."""
    return max(REFINE_MIN_TIME, REFINE_MIN_TIME * ((limit - used) // REFINE_MIN_TIME))


def followed(res: ToptResult) -> bool:
    """Whether the executed robot follows the plan's waypoints (True where not checked)."""
    return bool(res.stats.get("reshoot", {}).get("reached", True))


def refine_until_followed(res: ToptResult, options: ToptOptions,
                          solve: Callable[[ToptOptions, Guess], ToptResult]) -> ToptResult:
    """``res``, or the solve with finer shooting from it (module docstring); ``solve``
    runs one solve with the given options from a guess."""
    limit = options.time_limit
    while (res.feasible and not followed(res) and options.rk4_substeps < MAX_RK4_SUBSTEPS
           and limit - res.solve_time_s >= REFINE_MIN_TIME):
        options = replace(options, rk4_substeps=2 * options.rk4_substeps,
                          time_limit=time_left(limit, res.solve_time_s))
        point = Guess(res.positions, res.velocities, res.powers, "coarser shooting")
        res = with_effort(solve(options, point), [res])
    if res.feasible and not followed(res):
        fix = res.stats["reshoot"]
        res = replace(res, status=Status.FAILED, solver_status=(
            f"{res.solver_status}; the executed robot cannot follow the optimized path at "
            f"{options.rk4_substeps} RK4 substeps (it leaves it by {fix['max_miss']:.3g} map "
            f"units in segment {fix['failed_at']}: flat ground or a critical point between "
            "waypoints)"))
    return res
