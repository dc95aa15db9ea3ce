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
    ``rejected_plan``, a guess for T-OPT, with ``failed_segment`` (where re-aiming could
    not follow it, else where its robot stopped), and ``plan_rrt`` searches again; the
    check's time counts in the search's, and the check stops where ``time_limit`` runs out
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

    why, failed = _failure(hill, res.plan, watch)
    if why is not None and reaim and time.perf_counter() < deadline:
        fixed, unfollowed = _reaimed(hill, res.plan, deadline)
        if fixed is not None and _failure(hill, fixed, watch)[0] is None:
            return replace(res, plan=fixed,
                           solve_time_s=res.solve_time_s + time.perf_counter() - t0)
        failed = unfollowed if unfollowed is not None else failed
    if why is None:
        return replace(res, solve_time_s=res.solve_time_s + time.perf_counter() - t0)
    return replace(res, found=False, plan=None, rejected_plan=res.plan, reason=why,
                   failed_segment=failed,
                   solve_time_s=res.solve_time_s + time.perf_counter() - t0)


def _failure(hill: Hill, plan: Plan, watch: Callable[..., None]
             ) -> tuple[str | None, int | None]:
    """Why the plan's executed robot (``convnav.simulate``, 3 particles) fails, or None,
    and the segment where it stopped (None where it ran every segment or was not
    checked)."""
    from convnav.simulate import SimulationError, simulate

    done = [0]  # segments the executed robot has finished

    def count(k: int, *rest: object) -> None:
        watch(k, *rest)
        done[0] = k + 1

    try:
        sim = simulate(plan, hill, particles=3, prove=False, observer=count)
    except _OutOfTime as exc:
        return (f"time budget exhausted while the found path's executed robot was run "
                f"(segment {exc.args[0]} of {len(plan.segments)}; not checked)"), None
    except SimulationError as exc:
        return f"the found path's executed robot stops: {exc}", done[0]
    if sim.goal_reached:
        return None, None
    return ("the found path's executed robot (convnav.simulate) ends outside the goal "
            "square"), None


def _reaimed(hill: Hill, plan: Plan, deadline: float) -> tuple[Plan | None, int | None]:
    """The plan re-aimed through its nodes (``convnav.reshoot``), or None where the
    executed robot cannot be put on them before ``deadline``, with the segment that it
    could not be aimed along (None where that is not known)."""
    from convnav.flat import min_slope
    from convnav.reshoot import EXECUTION_FACTOR, reshoot

    if plan.waypoints is None:
        return None, None
    fix = reshoot(hill, plan.segments, plan.waypoints,
                  floor=EXECUTION_FACTOR * min_slope(hill),
                  left=lambda: deadline - time.perf_counter())
    if not fix.followed:
        return None, None if fix.out_of_time else fix.failed_at
    return replace(plan, segments=fix.segments,
                   meta={**plan.meta, "reaimed": fix.summary()}), None
