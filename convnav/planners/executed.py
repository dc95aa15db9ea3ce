"""B-RRT's path run as a user's ``simulate`` runs it, before the planner calls it found."""

from __future__ import annotations

import time
from dataclasses import replace

from convnav.flat import planning_slope
from convnav.hill import Hill
from convnav.planners.rrt import RrtResult


class _OutOfTime(Exception):
    """The time limit ran out while a found path's robot was run (the segment reached)."""


def executed_check(hill: Hill, res: RrtResult, time_limit: float) -> RrtResult:
    """``res``, or a failure where the found path's robot, run from the start through the
    whole plan as a user's ``simulate`` runs it, stops on flat ground or ends outside the
    goal square. Only on ground that can be flat (grids, DEMs): each action keeps off flat
    ground where the tree integrates it, from its parent node, but a path that amplifies
    the difference between that and the chained run can still reach it (measured on a
    Jacksboro crop, 2 of 50 B-RRT paths stopped at segments 15 and 86). The path is kept as
    ``rejected_plan``, a guess for T-OPT, and ``plan_rrt`` searches again; the check's time
    counts in the search's, and the check stops where the search's ``time_limit`` runs out
    (measured on the Jacksboro crop: 1.5-5.5 s for paths of 67-274 segments, 2 cores under
    load), so that the planner keeps its limit; the path is then kept but not found."""
    from convnav.simulate import SimulationError, simulate

    if res.plan is None or not planning_slope(hill):
        return res
    t0 = time.perf_counter()
    deadline = t0 + time_limit - res.solve_time_s

    def watch(k: int, *_: object) -> None:
        if time.perf_counter() > deadline:
            raise _OutOfTime(k)

    try:
        sim = simulate(res.plan, hill, particles=3, prove=False, observer=watch)
    except _OutOfTime as exc:
        why = (f"time budget exhausted while the found path's executed robot was run "
               f"(segment {exc.args[0]} of {len(res.plan.segments)}; not checked)")
    except SimulationError as exc:
        why = f"the found path's executed robot stops: {exc}"
    else:
        if sim.goal_reached:
            return replace(res, solve_time_s=res.solve_time_s + time.perf_counter() - t0)
        why = "the found path's executed robot (convnav.simulate) ends outside the goal square"
    return replace(res, found=False, plan=None, rejected_plan=res.plan, reason=why,
                   solve_time_s=res.solve_time_s + time.perf_counter() - t0)
