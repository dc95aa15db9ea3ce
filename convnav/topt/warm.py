"""Building T-OPT's compiled problems before the solves that need them.

Every solve on one hill and shape reuses the NLP and IPOPT's solver object built by the
first (``Topt.nlp``, ``convnav.topt.ipopt.ipopt_solver``), and a solve's time limit counts
the builds it runs (``convnav.topt.deadline``). On rough ground a solve whose plan the
executed robot does not follow is refined at 4 and 8 RK4 substeps (``convnav.topt.rough``),
and those shapes build slowly: on the Jacksboro crop m8's two NLPs (feasibility and cost
phase) took 4.6 s at 2 substeps, 10.2 s at 4 and 19.8 s at 8, IPOPT's solver objects
0.2-0.8 s each (2 cores, beside another run). Inside a 60 s limit the 8-substep build
rarely fits after a first solve, so the refinement was skipped ("no time left to build and
solve it") although its solve might have fitted. A batch of solves on
one hill (``convnav experiment``) therefore builds them all once, before its first solve,
with ``Topt.prepare``; its time is reported apart (the experiment row's ``setup_s``).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import TYPE_CHECKING

from convnav.contraction import curvature_cells
from convnav.flat import max_slope, planning_slope
from convnav.hill import Hill
from convnav.topt.problem import Mode, Objective, ToptOptions
from convnav.topt.rough import finer_shooting, substep_cap

if TYPE_CHECKING:
    from convnav.topt.solve import Topt

# The bound on a segment's RK4 error estimate on ground that can be flat [map units], for
# the modes with a contraction constraint. On the Jacksboro crop m8's plans that the
# executed robot could not follow (pairs 7 and 9) had one segment each at p = 2 whose RK4
# end was 0.015 from the accurate one (pair 7: estimate 0.034), its path down to 0.7-1.4
# of the flat threshold; the median segment's error was 2e-7. With it m8 planned 28 of 50
# pairs there (15 before); m2 (no constraint) 44 against 48 and slower (median 49.6 s
# against 37.9 s), so the modes without a constraint start without it; the path term
# alone gets it when refined (``rough.finer_shooting``).
STEP_ERROR = 2e-3
# Under the same condition the feasibility phase stops at its first feasible iterate
# (``ToptOptions.stop_when_feasible``): m8 on the Jacksboro crop 45 of 50 with it, 28
# without (docs/hills.md).


def with_slopes(work: Hill, options: ToptOptions) -> ToptOptions:
    """``options`` with the slope bounds that are None set from the hill (map units): the
    flat-ground floor (``convnav.flat.planning_slope``), the steepest drivable slope, and,
    under a contraction constraint where the ground can be flat, the shooting's error bound
    (``STEP_ERROR``) and a feasibility phase that stops at its first feasible iterate. For
    the path term alone there, ``step_error`` stays None: no bound until refined."""
    if None not in (options.min_slope, options.max_slope, options.step_error,
                    options.stop_when_feasible):
        return options
    ceiling = max_slope(work) if options.max_slope is None else options.max_slope
    floor = planning_slope(work) if options.min_slope is None else options.min_slope
    can_be_flat = bool(planning_slope(work))  # the hill's, whatever min_slope is asked for
    bounded = can_be_flat and options.mode is not Mode.NONE
    # the path term alone (m1): none, and STEP_ERROR once refined (``rough.finer_shooting``)
    later = can_be_flat and options.objective is Objective.SHORTEST
    error = (STEP_ERROR if bounded else None if later else 0.0) \
        if options.step_error is None else options.step_error
    stop = bounded if options.stop_when_feasible is None else options.stop_when_feasible
    return replace(options, min_slope=floor, max_slope=ceiling or 0.0, step_error=error,
                   stop_when_feasible=stop)


def solve_shapes(work: Hill, options: ToptOptions) -> list[ToptOptions]:
    """The shapes a solve with ``options`` (slopes set) may build: its own; on rough ground
    also its feasibility phase's (the path term alone) and both at every RK4 substep count
    that refinement reaches (doubling up to ``rough.substep_cap``). The end-point
    objective builds its own problems (``convnav.topt.endpoint_solve``): none here."""
    if options.objective is Objective.ENDPOINT:
        return []
    if not planning_slope(work):
        return [options]
    out, cap = [], substep_cap(options)
    shapes = [replace(options, objective=objective)
              for objective in dict.fromkeys((Objective.SHORTEST, options.objective))]
    while True:
        out += shapes
        if 2 * shapes[0].rk4_substeps > cap:
            return out
        shapes = [finer_shooting(shape) for shape in shapes]


def prepare(topt: Topt, options: ToptOptions, backend: str) -> float:
    """Build ``solve_shapes``' NLPs, IPOPT's solver object for each (``backend`` "ipopt")
    and, under the path-wise rule, the hill's curvature cells; returns the seconds spent."""
    from convnav.topt.ipopt import ipopt_solver

    t = time.perf_counter()
    options = with_slopes(topt.work, options)
    if options.path_wise:
        curvature_cells(topt.work)
    for shape in solve_shapes(topt.work, options):
        nlp, _ = topt.nlp(shape)
        if backend == "ipopt":
            ipopt_solver(topt, nlp, shape)
    return time.perf_counter() - t
