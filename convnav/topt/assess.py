"""Whether a T-OPT result is a success, judged independently of the solver.

Success means three things together:
1. the solve converged and every constraint and bound holds to tolerance (``feasible``);
2. the mode's divergence constraint holds at every segment start, recomputed here with
   ``convnav.divergence`` (numpy, not the CasADi model the solver used);
3. the written plan, executed by ``convnav.simulate``, ends in the goal square.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from convnav.divergence import divergence_velocity
from convnav.hill import Hill
from convnav.pathcheck import proof_meta
from convnav.simulate import SimulationResult, simulate
from convnav.topt.problem import Mode, ToptOptions
from convnav.topt.result import Status, ToptResult


@dataclass(frozen=True)
class Assessment:
    """The verdict on one T-OPT result, with the figures behind it."""
    success: bool
    feasible: bool
    constraints_hold: bool
    goal_reached: bool
    drift: float  # |executed end - optimized final waypoint| [plan units]
    simulation: SimulationResult


def constraints_hold(result: ToptResult, hill: Hill, mode: Mode) -> bool:
    """The mode's constraint, D < 0, at every waypoint that starts a segment."""
    if mode is Mode.NONE:
        return True
    d = divergence_velocity(hill, result.positions[:-1], result.velocities[:-1],
                            result.powers[:-1])
    values = d.maximum if mode is Mode.DM else d.average
    return bool(np.all(values < 0.0))


def assess(result: ToptResult, hill: Hill, mode: Mode) -> Assessment:
    """Judge ``result`` independently of the solver (see the module docstring)."""
    sim = simulate(result.plan, hill)
    held = constraints_hold(result, hill, mode)
    drift = float(np.linalg.norm(sim.end - result.positions[-1]))
    return Assessment(
        success=result.feasible and held and sim.goal_reached,
        feasible=result.feasible, constraints_hold=held, goal_reached=sim.goal_reached,
        drift=drift, simulation=sim,
    )


def proven_path(result: ToptResult, options: ToptOptions, hill: Hill) -> ToptResult:
    """Under the path-wise D_m rule, a feasible result is a success only when D_m < 0 is
    proven along its whole executed path (``convnav.pathcheck``); otherwise it is
    reported as failed, with the figures. The proof is in the plan's meta
    (``path_contraction``) and counts as solve time."""
    if not (options.path_wise and result.feasible):
        return result
    t = time.perf_counter()
    sim = simulate(result.plan, hill, particles=3)
    proof = proof_meta(sim)
    stats = {**result.stats, "path_max_D_m": sim.path_max_D_m}
    plan = replace(result.plan, meta={**result.plan.meta, "path_contraction": proof})
    result = replace(result, solve_time_s=result.solve_time_s + time.perf_counter() - t,
                     plan=plan)
    if sim.path_contracting:
        return replace(result, stats=stats)
    why = (f"the dense path check finds D_m = {sim.path_max_D_m:.3g} >= 0 between "
           "waypoints" if sim.path_contraction == "refuted" else
           "D_m < 0 between the path's samples is not proven within the refinement "
           "budget")
    return replace(result, status=Status.FAILED, stats=stats,
                   solver_status=f"{result.solver_status}; {why}")
