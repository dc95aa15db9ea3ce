"""T-OPT on rough terrain: finer shooting where the executed robot leaves the optimized path.

After a solve on ground that can be flat, ``convnav.reshoot`` re-aims every segment so
that the executed robot passes through the waypoints. Where it cannot (the accurate flow of
a segment crosses flat ground or a critical point between the RK4 substeps that the NLP
checked), the problem is solved again from that solution with twice the RK4 substeps, up to
``substep_cap`` and within what is left of the time limit; m1 also gets the shooting's
error bound then (``finer_shooting``). A plan that re-aiming breaks
(its mode's constraint fails where the executed robot really starts a segment) is solved
again with a wider margin (MARGIN_GROWTH). A plan still not followed is reported as failed,
with the segment named.

A cost phase (the second of ``Topt``'s two phases) that stops at its limit without
converging hands back its best feasible iterate (``best_cost_iterate``) when that beats the
feasibility phase's solution on the full cost; before, the plan fell back to the
feasibility phase's (the path term alone). On the Jacksboro DEM IPOPT's cost phase rarely
converges: the convergent objective keeps falling for hundreds of iterations through ground
whose curvature changes from cell to cell.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from convnav.controller import power_field
from convnav.discretization import Discretization
from convnav.divergence import divergence_heading
from convnav.flat import planning_slope
from convnav.hill import Hill
from convnav.reshoot import PowerRepair, Reshoot
from convnav.topt.backend import BackendOutput
from convnav.topt.deadline import STEP_S, capped_limit
from convnav.topt.nlp import ToptNlp
from convnav.topt.problem import Guess, Mode, Objective, ToptOptions
from convnav.topt.result import Status, ToptResult, with_effort

MAX_RK4_SUBSTEPS = 8
REFINE_MIN_TIME = STEP_S  # s: a further solve starts only with this much of the limit left
# s of a solve's deadline kept back on rough ground for the re-aiming after its last run and
# the executed-end check (``deadline.Clock.running``; measured on the Jacksboro DEM, 2 cores
# under load: 1.3 s and up to 2.8 s; without it m2 ran 58-66 s against 60)
FINISH_RESERVE = 6.0


def substep_cap(options: ToptOptions) -> int:
    """The most RK4 substeps refinement takes ``options`` to: MAX_RK4_SUBSTEPS, or fewer on
    a grid of more segments than the default (a coarse raster's split grid,
    ``convnav.topt.coarse``), so that the NLP's RK4 steps over the horizon, and its build's
    memory, stay within the default grid's at MAX_RK4_SUBSTEPS: on topobathy an experiment
    worker building m2's and m8's shapes at N = 50 and N = 99 up to 8 substeps was killed
    out of memory at 12 GB (two workers, 24 GB)."""
    steps = MAX_RK4_SUBSTEPS * Discretization().segments
    return max(options.rk4_substeps, min(MAX_RK4_SUBSTEPS, steps // options.grid.segments))


def finer_shooting(options: ToptOptions) -> ToptOptions:
    """The options of the next refinement: twice the RK4 substeps, and for the path term
    alone on ground that can be flat, the shooting's error bound that the constrained
    modes have from the start (``warm.STEP_ERROR``), where ``step_error`` is None (the
    hill's: m1's on such ground). An explicit 0 is kept, and so is m2's feasibility phase,
    which inherits m2's 0. Measured on matplotlib's topobathy DEM (2.4 km cells), m1 on 50
    pairs: 35 planned with it against 31 without; with the bound from the first solve on,
    32 (docs/hills.md)."""
    from convnav.topt.warm import STEP_ERROR

    finer = replace(options, rk4_substeps=2 * options.rk4_substeps)
    if (options.step_error is None and options.objective is Objective.SHORTEST
            and options.min_slope):
        finer = replace(finer, step_error=STEP_ERROR)
    return finer


def time_left(limit: float, used: float) -> float:
    """What is left of ``limit`` after ``used`` seconds, rounded as ``capped_limit`` rounds
    it (solvers are cached per limit), at least REFINE_MIN_TIME."""
    return capped_limit(limit, max(limit - used, REFINE_MIN_TIME)) or REFINE_MIN_TIME


def spent(res: ToptResult) -> float:
    """Seconds of the time limit a result has used: solving and building its NLPs."""
    return res.solve_time_s + res.build_time_s


def followed(res: ToptResult) -> bool:
    """Whether the executed robot follows the plan's waypoints (True where not checked):
    ``convnav.reshoot.Reshoot.followed``, and the mode's constraint holds where it
    really starts each segment (``violated_at_executed_starts``)."""
    fix = res.stats.get("reshoot", {})
    return bool(fix.get("followed", fix.get("reached", True)))


def executed_d(hill: Hill, q: np.ndarray, theta: np.ndarray, p: np.ndarray,
               alpha: np.ndarray, mode: Mode) -> np.ndarray:
    """D_a or D_m per unit length (1 / map unit) at points q (n, 2) under the controls
    (theta, p, alpha) (n,) each, as the NLP writes (22)/(23). It does not depend on alpha,
    and D_a is linear in p at a fixed theta."""
    d = divergence_heading(hill, q, theta, p, alpha)
    speed = np.linalg.norm(power_field(hill, q, theta, p, alpha), axis=-1)
    return (d.maximum if mode is Mode.DM else d.average) / speed


def violated_at_executed_starts(hill: Hill, fix: Reshoot, options: ToptOptions
                                ) -> int | None:
    """The first segment whose executed start (``fix.starts``: its waypoint, or near it
    where the segment before could only come close) breaks the mode's waypoint constraint,
    the paper's strict D_a < 0 or D_m < 0 (22)/(23), under its re-aimed controls; None when
    every one holds, or the mode has none. The NLP holds D <= -margin at its own velocities,
    and re-aiming turns a heading by up to a degree: where D is steep in the heading (near
    flat ground) that breaks it. Measured on Jacksboro m8 pair 3 (4 RK4 substeps): 23 of 49
    starts at the margin, and after re-aiming D_a = +0.003 at segment 2 and +3.56 at 31."""
    if options.mode is Mode.NONE or fix.starts is None:
        return None
    seg = fix.segments
    d = executed_d(hill, fix.starts, seg.theta, seg.p, seg.alpha, options.mode)
    bad = np.flatnonzero(~(d < 0.0))
    return int(bad[0]) if bad.size else None


def d_a_repair(hill: Hill, options: ToptOptions) -> PowerRepair | None:
    """For ``reshoot``: under D_a < 0 with p free, the power that puts a re-aimed segment's
    D_a at its start to -2 margin (it is linear in p), clipped to the bounds, where D_a < 0
    fails there and that power meets it; None otherwise, and for other modes. Re-aiming
    then restores the waypoint, and the check above decides."""
    lo, hi = options.p_bounds
    if options.mode is not Mode.DA or lo == hi:
        return None

    def repair(z: np.ndarray, theta: float, p: float, alpha: float) -> float | None:
        at = executed_d(hill, np.array([z, z, z]), np.full(3, theta), np.array([p, 0.0, 1.0]),
                        np.full(3, alpha), Mode.DA)
        if at[0] < 0.0 or at[2] == at[1]:
            return None
        better = float(np.clip((-2.0 * options.margin - at[1]) / (at[2] - at[1]), lo, hi))
        # a power that cannot meet it would only move the segment's end
        return None if better == p or not at[1] + better * (at[2] - at[1]) < 0.0 else better

    return repair


# A plan that re-aiming breaks (the mode's constraint fails where the executed robot really
# starts a segment) is solved again from itself with the margin times MARGIN_GROWTH, up to
# MARGIN_ROUNDS times: the margin is what the re-aimed heading may move D before it breaks,
# and it is an NLP parameter (no rebuild). Measured on the Jacksboro crop, m8 pair 0: at
# the default 1e-3 re-aiming broke D_a < 0 at segment 24 (8 RK4 substeps); solved with
# 1e-2 from the start it converged and was followed (15.5 s).
MARGIN_GROWTH = 10.0
MARGIN_ROUNDS = 2
MIN_MARGIN = 1e-4  # 1 / map unit: what a zero margin grows from


def broken_by_reaiming(res: ToptResult) -> bool:
    """Whether ``res`` is feasible but not followed only because its mode's constraint
    fails at an executed segment start under the re-aimed controls (every segment ran and
    ended on its waypoint: ``violated_at_executed_starts``)."""
    fix = res.stats.get("reshoot", {})
    return (res.feasible and not followed(res) and fix.get("failed_at") is not None
            and not fix.get("out_of_time") and math.isfinite(fix.get("max_miss", math.inf)))


def refine_until_followed(res: ToptResult, options: ToptOptions,
                          solve: Callable[[ToptOptions, Guess], ToptResult],
                          affords: Callable[[ToptOptions], bool] = lambda o: True
                          ) -> ToptResult:
    """``res``, or the solve with finer shooting from it, then with a wider margin where
    re-aiming breaks the mode's constraint (module docstring); ``solve``
    runs one solve with the given options from a guess; ``affords`` says whether the time
    left covers one (its NLP's build included: ``convnav.topt.deadline.Clock.affords``)."""
    limit, short = options.time_limit, ""
    while (res.feasible and not followed(res) and 2 * options.rk4_substeps <= substep_cap(options)
           and limit - spent(res) >= REFINE_MIN_TIME):
        finer = replace(finer_shooting(options), time_limit=time_left(limit, spent(res)))
        if not affords(finer):
            short = f"; no time left to build and solve it at {finer.rk4_substeps} substeps"
            break
        options = finer
        point = Guess(res.positions, res.velocities, res.powers, "coarser shooting")
        res = with_effort(solve(options, point), [res])
    for _ in range(MARGIN_ROUNDS):
        if not (broken_by_reaiming(res) and limit - spent(res) >= REFINE_MIN_TIME):
            break
        wider = replace(options, margin=MARGIN_GROWTH * max(options.margin, MIN_MARGIN),
                        time_limit=time_left(limit, spent(res)))
        if not affords(wider):
            short += f"; no time left to solve it again with margin {wider.margin:g}"
            break
        point = Guess(res.positions, res.velocities, res.powers, "narrower margin")
        again = with_effort(solve(wider, point), [res])
        if not again.feasible:
            short += (f"; solved again with margin {wider.margin:g}, it ended "
                      f"{again.status.value}")
            res = replace(res, iterations=again.iterations, solve_time_s=again.solve_time_s,
                          build_time_s=again.build_time_s)
            break
        options, res = wider, again
    if res.feasible and not followed(res):
        fix = res.stats["reshoot"]
        if fix.get("out_of_time"):
            return replace(res, status=Status.TIME_LIMIT, solver_status=(
                f"{res.solver_status}; the time limit ran out while re-aiming segment "
                f"{fix['failed_at']} for the executed robot{short}"))
        if fix.get("failed_at") is None:
            why = (f"it ends a segment {fix['max_relative_miss']:.3g} of its step off its "
                   f"waypoint ({fix['max_miss']:.3g} map units): a separatrix of the flow")
        elif broken_by_reaiming(res):
            why = (f"where it starts segment {fix['failed_at']}, under its re-aimed "
                   f"controls, the {options.mode.value} constraint fails")
        else:
            why = (f"segment {fix['failed_at']} fails: flat ground or a critical point "
                   "between waypoints")
        res = replace(res, status=Status.FAILED, solver_status=(
            f"{res.solver_status}; the executed robot cannot follow the optimized path at "
            f"{options.rk4_substeps} RK4 substeps ({why}){short}"))
    return res


def executed_end_check(res: ToptResult, hill: Hill) -> ToptResult:
    """``res`` (in plan units), or a failure where ``convnav.simulate``'s nominal robot,
    started at the start and run through the whole plan as a user's ``simulate`` runs it,
    does not end in the goal square or stops on flat ground. ``reshoot`` chains its
    segments in map units; a plan that amplifies a micrometre of difference (the unit
    conversion's round-off) into the goal square's size passes that check and misses here:
    measured on the Jacksboro crop, m1 pair 12 leaves its waypoints by 1 mm after 30
    segments and by 77 m three segments later (1.26 km at the end). It runs ``simulate``'s
    default swarm, as a user's ``simulate`` and the experiment do: the particles share the
    integrator's steps, and with 3 of them a plan whose nominal grazed the flat threshold
    (the 180 m crop, m1 pair 25: |grad h| = 0.0175 at segment 44) passed here and stopped
    in the experiment's 40-particle run."""
    from convnav.simulate import SimulationError, simulate

    if not res.feasible:
        return res
    try:
        sim = simulate(res.plan, hill, prove=False)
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
    why = ("stopped at its first feasible iterate (stop_when_feasible)"
           if out.solver_status == "User_Requested_Stop" else "the plan is its best feasible "
           "iterate")
    return replace(out, w=best, status=Status.FEASIBLE, solver_status=(
        f"{out.solver_status}; {why} (iteration {out.best_iteration}): every constraint met, "
        "not proven optimal"))
