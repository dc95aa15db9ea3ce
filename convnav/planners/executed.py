"""B-RRT's path run as a user's ``simulate`` runs it, before the planner calls it found."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace

from convnav.flat import planning_slope
from convnav.hill import Hill
from convnav.plan import Plan
from convnav.planners.rrt import RrtResult


class _OutOfTime(Exception):
    """The time limit ran out while a found path's robot was run (the segment reached)."""


def executed_check(hill: Hill, res: RrtResult, time_limit: float,
                   reaim: bool = False) -> RrtResult:
    """``res``, or a failure where the found path's robot, run from the start through the
    whole plan as a user's ``simulate`` runs it, stops on flat ground or ends outside the
    goal square. Only on ground that can be flat (grids, DEMs): each action keeps off flat
    ground where the tree integrates it, from its parent node, but a path that amplifies
    the difference between that and the chained run can still reach it (measured on a
    Jacksboro crop, 2 of 50 B-RRT paths stopped at segments 15 and 86). The path is kept as
    ``rejected_plan``, a guess for T-OPT, and ``plan_rrt`` searches again; the check's time
    counts in the search's, and the check stops where the search's ``time_limit`` runs out
    (measured on the Jacksboro crop: 1.5-5.5 s for paths of 67-274 segments, 2 cores under
    load), so that the planner keeps its limit; the path is then kept but not found.

    ``reaim`` (searches without a contraction constraint): a path that fails so is first
    re-aimed as T-OPT's plans are (``convnav.reshoot``: each action's heading and gain
    corrected on an accurate integrator, from where the executed robot really is, so that
    it passes through the tree's nodes), and found when the re-aimed plan passes. Measured
    on the topobathy DEM (2.4 km cells), the tree's two RK4 steps per action miss the
    accurate end by up to 15% of an action on a few actions of a path, and a divergent
    path takes the robot from there onto flat ground. Under a constraint the tree checked
    D at its own nodes' headings, which re-aiming would change, so there it is not done."""
    if res.plan is None or not planning_slope(hill):
        return res
    t0 = time.perf_counter()
    deadline = t0 + time_limit - res.solve_time_s

    def watch(k: int, *_: object) -> None:
        if time.perf_counter() > deadline:
            raise _OutOfTime(k)

    why = _failure(hill, res.plan, watch)
    if why is not None and reaim and time.perf_counter() < deadline:
        fixed = _reaimed(hill, res.plan, deadline)
        if fixed is not None and _failure(hill, fixed, watch) is None:
            return replace(res, plan=fixed,
                           solve_time_s=res.solve_time_s + time.perf_counter() - t0)
    if why is None:
        return replace(res, solve_time_s=res.solve_time_s + time.perf_counter() - t0)
    return replace(res, found=False, plan=None, rejected_plan=res.plan, reason=why,
                   solve_time_s=res.solve_time_s + time.perf_counter() - t0)


def _failure(hill: Hill, plan: Plan, watch: Callable[..., None]) -> str | None:
    """Why the plan's executed robot (``convnav.simulate``, 3 particles) fails, or None."""
    from convnav.simulate import SimulationError, simulate

    try:
        sim = simulate(plan, hill, particles=3, prove=False, observer=watch)
    except _OutOfTime as exc:
        return (f"time budget exhausted while the found path's executed robot was run "
                f"(segment {exc.args[0]} of {len(plan.segments)}; not checked)")
    except SimulationError as exc:
        return f"the found path's executed robot stops: {exc}"
    if sim.goal_reached:
        return None
    return "the found path's executed robot (convnav.simulate) ends outside the goal square"


def _reaimed(hill: Hill, plan: Plan, deadline: float) -> Plan | None:
    """The plan re-aimed through its nodes (``convnav.reshoot``), or None where the
    executed robot cannot be put on them before ``deadline``."""
    from convnav.flat import min_slope
    from convnav.reshoot import EXECUTION_FACTOR, reshoot

    if plan.waypoints is None:
        return None
    fix = reshoot(hill, plan.segments, plan.waypoints,
                  floor=EXECUTION_FACTOR * min_slope(hill),
                  left=lambda: deadline - time.perf_counter())
    if not fix.followed:
        return None
    return replace(plan, segments=fix.segments,
                   meta={**plan.meta, "reaimed": fix.summary()})
