"""T-OPT on rough terrain: finer shooting where the executed robot leaves the optimized path.

After a solve on ground that can be flat, ``convnav.topt.reshoot`` re-aims every segment so
that the executed robot passes through the waypoints. Where it cannot (the accurate flow of
a segment crosses flat ground or a critical point between the RK4 substeps that the NLP
checked), the problem is solved again from that solution with twice the RK4 substeps, up to
MAX_RK4_SUBSTEPS and within what is left of the time limit; a plan still not followed is
reported as failed, with the segment named.

A cost phase (the second of ``Topt``'s two phases) that stops at its limit without
converging hands back its best feasible iterate (``best_cost_iterate``) when that beats the
feasibility phase's solution on the full cost; before, the plan fell back to the
feasibility phase's (the path term alone). On the Jacksboro DEM IPOPT's cost phase rarely
converges: the convergent objective keeps falling for hundreds of iterations through ground
whose curvature changes from cell to cell.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from convnav.flat import planning_slope
from convnav.hill import Hill
from convnav.topt.backend import BackendOutput
from convnav.topt.nlp import ToptNlp
from convnav.topt.problem import Guess, Objective, ToptOptions
from convnav.topt.result import Status, ToptResult, with_effort

MAX_RK4_SUBSTEPS = 8
REFINE_MIN_TIME = 5.0  # s: a further solve starts only with this much of the limit left
# s kept back from a cost phase's limit for its NLP build and the re-aiming after it
# (measured on the Jacksboro DEM, 2 cores under load: 1.3 s and up to 2.8 s; without it m2
# ran 58-66 s against 60)
FINISH_RESERVE = 6.0


def time_left(limit: float, used: float) -> float:
    """What is left of ``limit`` after ``used`` seconds, in whole REFINE_MIN_TIME steps (so
    that few solver objects, which are cached per limit, are built), at least one step."""
    return max(REFINE_MIN_TIME, REFINE_MIN_TIME * ((limit - used) // REFINE_MIN_TIME))


def spent(res: ToptResult) -> float:
    """Seconds of the time limit a result has used: solving and building its NLPs."""
    return res.solve_time_s + res.build_time_s


def followed(res: ToptResult) -> bool:
    """Whether the executed robot follows the plan's waypoints (True where not checked)."""
    return bool(res.stats.get("reshoot", {}).get("reached", True))


def refine_until_followed(res: ToptResult, options: ToptOptions,
                          solve: Callable[[ToptOptions, Guess], ToptResult],
                          affords: Callable[[ToptOptions], bool] = lambda o: True
                          ) -> ToptResult:
    """``res``, or the solve with finer shooting from it (module docstring); ``solve``
    runs one solve with the given options from a guess; ``affords`` says whether the time
    left covers one (its NLP's build included: ``convnav.topt.deadline.Clock.affords``)."""
    limit, short = options.time_limit, ""
    while (res.feasible and not followed(res) and options.rk4_substeps < MAX_RK4_SUBSTEPS
           and limit - spent(res) >= REFINE_MIN_TIME):
        finer = replace(options, rk4_substeps=2 * options.rk4_substeps,
                        time_limit=time_left(limit, spent(res)))
        if not affords(finer):
            short = f"; no time left to build and solve it at {finer.rk4_substeps} substeps"
            break
        options = finer
        point = Guess(res.positions, res.velocities, res.powers, "coarser shooting")
        res = with_effort(solve(options, point), [res])
    if res.feasible and not followed(res):
        fix = res.stats["reshoot"]
        if fix.get("out_of_time"):
            return replace(res, status=Status.TIME_LIMIT, solver_status=(
                f"{res.solver_status}; the time limit ran out while re-aiming segment "
                f"{fix['failed_at']} for the executed robot{short}"))
        res = replace(res, status=Status.FAILED, solver_status=(
            f"{res.solver_status}; the executed robot cannot follow the optimized path at "
            f"{options.rk4_substeps} RK4 substeps (it leaves it by {fix['max_miss']:.3g} map "
            f"units in segment {fix['failed_at']}: flat ground or a critical point between "
            f"waypoints){short}"))
    return res


def executed_end_check(res: ToptResult, hill: Hill) -> ToptResult:
    """``res`` (in plan units), or a failure where ``convnav.simulate``'s nominal robot,
    started at the start and run through the whole plan as a user's ``simulate`` runs it,
    does not end in the goal square or stops on flat ground. ``reshoot`` chains its
    segments in map units; a plan that amplifies a micrometre of difference (the unit
    conversion's round-off) into the goal square's size passes that check and misses here:
    measured on the Jacksboro crop, m1 pair 12 leaves its waypoints by 1 mm after 30
    segments and by 77 m three segments later (1.26 km at the end)."""
    from convnav.simulate import SimulationError, simulate

    if not res.feasible:
        return res
    try:
        sim = simulate(res.plan, hill, particles=3, prove=False)
    except SimulationError as exc:
        why = f"its executed robot stops: {exc}"
    else:
        if sim.goal_reached:
            return res
        miss = float(np.linalg.norm(sim.end - res.positions[-1]))
        why = (f"its executed robot (convnav.simulate, from the start) ends {miss:.4g} plan "
               "units from the last waypoint, outside the goal square: the plan amplifies "
               "round-off into that")
    return replace(res, status=Status.FAILED, solver_status=f"{res.solver_status}; {why}",
                   stats={**res.stats, "executed_goal_reached": False})


def best_cost_iterate(out: BackendOutput, nlp: ToptNlp, w0: np.ndarray, prm: np.ndarray,
                      phase1: ToptResult) -> BackendOutput:
    """``out`` of a cost phase started from the feasibility phase's solution w0, or, when it
    stopped without converging, its best feasible iterate where that has a lower full cost
    than w0. The status is then the feasibility phase's (the plan meets every constraint,
    as that phase's does) and ``solver_status`` and ``stats["cost_phase"]`` say what
    happened."""
    best = out.best_feasible
    if out.status.converged or best is None or not phase1.feasible:
        return out
    f_best = float(np.asarray(nlp.f_obj(best, prm)[0]).item())
    f_start = float(np.asarray(nlp.f_obj(w0, prm)[0]).item())
    if not f_best < f_start:
        return out
    digest = {"status": out.status.value, "solver_status": out.solver_status,
              "best_iteration": out.best_iteration, "objective_start": f_start,
              "objective_best": f_best}
    return replace(
        out, w=best, status=phase1.status, stats={**out.stats, "cost_phase": digest},
        solver_status=(f"{phase1.solver_status}; the cost phase stopped ({out.solver_status}"
                       f"), so the plan is its best feasible iterate (iteration "
                       f"{out.best_iteration}, objective {f_best:.4g} against the "
                       f"feasibility phase's {f_start:.4g})"))


def best_iterate(out: BackendOutput, nlp: ToptNlp, w0: np.ndarray, prm: np.ndarray,
                 phase1: ToptResult | None, options: ToptOptions, hill: Hill) -> BackendOutput:
    """``out``, or the best feasible iterate it passed through where it stopped without
    converging: for a cost phase, ``best_cost_iterate``; for the path term alone (m1, and
    every mode's feasibility phase) on ground that can be flat, that iterate with status
    FEASIBLE, its ``solver_status`` saying so. A feasibility phase needs no more than a
    feasible point to start its cost phase from, and an m1 plan so found meets every
    constraint but is not proven shortest. Measured on the Jacksboro crop: m8's feasibility
    phase ended at the time limit on pairs 1-3 after passing feasible iterates at
    iterations 18-494."""
    if phase1 is not None:
        return best_cost_iterate(out, nlp, w0, prm, phase1)
    best = out.best_feasible
    if (out.status.converged or best is None or options.objective is not Objective.SHORTEST
            or not planning_slope(hill)):
        return out
    return replace(out, w=best, status=Status.FEASIBLE, solver_status=(
        f"{out.solver_status}; the plan is its best feasible iterate (iteration "
        f"{out.best_iteration}): every constraint met, not proven optimal"))
