"""Whether a T-OPT result is a success, judged independently of the solver.

Success means three things together:
1. the solve converged and every constraint and bound holds to tolerance (``feasible``);
2. the mode's divergence constraint holds at every segment start, recomputed here with
   ``convnav.divergence`` (numpy, not the CasADi model the solver used);
3. the written plan, executed by ``convnav.simulate``, ends in the goal square.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from convnav.divergence import divergence_velocity
from convnav.hill import Hill
from convnav.simulate import SimulationResult, simulate
from convnav.topt.problem import Mode
from convnav.topt.result import ToptResult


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
