"""T-OPT on rough terrain: the traversable-path guess and the re-aimed segments, on the
small DEM with a flat floor (tests/problems.py)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from convnav.cellpath import traversable_path
from convnav.controller import power_field
from convnav.flat import planning_slope
from convnav.hill import hill_from_spec
from convnav.plan import Plan, Segments
from convnav.reshoot import reshoot
from convnav.scale import working_hill
from convnav.simulate import simulate
from convnav.topt.presets import TOPT_PRESETS
from convnav.topt.problem import ToptOptions, crosses_bounds
from convnav.topt.solve import Topt
from tests.problems import write_small_dem

START, GOAL = (2.0, 16.0), (16.0, 2.0)  # metres: the straight line crosses the flat floor
# A nearer goal for the tests of B-RRT's checks, its restarts and T-OPT's retry: its m3
# search (seed 0) takes 1,362 iterations against 10,633 to GOAL, and what those tests check
# does not need the floor.
NEAR = (8.0, 6.0)


@pytest.fixture(scope="module")
def hill(tmp_path_factory: pytest.TempPathFactory) -> object:
    spec = write_small_dem(tmp_path_factory.mktemp("rough"))
    return hill_from_spec(json.loads(Path(spec).read_text()), Path(spec).parent)


def test_the_traversable_path_goes_around_the_flat_floor(hill: object) -> None:
    work, s = working_hill(hill)  # type: ignore[arg-type]
    floor = planning_slope(work)
    a, b = np.array(START) / s, np.array(GOAL) / s
    options = ToptOptions(min_slope=floor, max_slope=0.0)
    assert crosses_bounds(work, np.array([a, b]), options)
    path = traversable_path(work, a, b, floor, np.inf)
    assert path is not None
    assert np.allclose(path[0], a) and np.allclose(path[-1], b)
    assert not crosses_bounds(work, path[1:-1], options)  # its lattice part stays off it
    # ground steeper everywhere than a window's ceiling leaves no path
    assert traversable_path(work, a, b, floor, 1.2 * floor) is None


def test_reshoot_puts_the_executed_robot_on_every_waypoint(hill: object) -> None:
    h = hill
    rng = np.random.default_rng(3)
    k = 6
    seg = Segments(theta=rng.uniform(-0.6, 0.6, k), p=np.full(k, 1.2),
                   alpha=np.full(k, 0.05), duration=np.full(k, 40.0))
    pts = [np.array([30.0, 30.0])]
    for i in range(k):  # the waypoints: the accurate flow of the true controls
        def f(_t: float, y: np.ndarray, i: int = i) -> np.ndarray:
            return power_field(h, y[None], seg.theta[i:i + 1], seg.p[i:i + 1],  # type: ignore[arg-type]
                               seg.alpha[i:i + 1])[0]
        pts.append(solve_ivp(f, (0, 40.0), pts[-1], method="DOP853", rtol=1e-12,
                             atol=1e-12).y[:, -1])
    wp = np.array(pts)
    off = Segments(theta=seg.theta + 0.01, p=seg.p, alpha=seg.alpha * 1.01,
                   duration=seg.duration)
    fix = reshoot(h, off, wp)  # type: ignore[arg-type]
    assert fix.reached and fix.max_miss_before > 1e-2 and fix.max_miss < 1e-6
    assert np.allclose(fix.segments.theta, seg.theta, atol=1e-6)
    assert np.allclose(fix.segments.alpha, seg.alpha, rtol=1e-6)
    plan = Plan(hill=h.spec(), start=tuple(wp[0]), goal=tuple(wp[-1]),  # type: ignore[attr-defined]
                segments=fix.segments, goal_half_width=1.0, method="test")
    assert np.linalg.norm(simulate(plan, h, particles=3).end - wp[-1]) < 1e-5  # type: ignore[arg-type]


def test_topt_crosses_rough_ground_and_the_robot_follows(hill: object) -> None:
    res = Topt(hill).solve(START, GOAL, TOPT_PRESETS["m1"], method="m1")  # type: ignore[arg-type]
    assert res.feasible, res.solver_status
    assert res.plan.meta["init"] == "traversable_path"
    assert res.stats["reshoot"]["reached"]
    sim = simulate(res.plan, hill, particles=3)  # type: ignore[arg-type]
    assert sim.goal_reached
    assert np.linalg.norm(sim.end - res.positions[-1]) < 1e-4


def test_a_cost_phase_cut_off_hands_back_its_best_feasible_iterate() -> None:
    """IPOPT's iterates are watched: a cost phase stopped at its iteration limit returns the
    lowest-cost iterate that meets every constraint, which beats its start (the feasibility
    phase's solution); with too few iterations to reach one, nothing is substituted."""
    from dataclasses import replace

    from convnav.hill import PaperHill
    from convnav.planning import PlanningProblem
    from convnav.topt.ipopt import solve_ipopt
    from convnav.topt.nlp import violation_report
    from convnav.topt.problem import Guess
    from convnav.topt.result import FEASIBILITY_TOL, Status
    from convnav.topt.rough import best_cost_iterate

    paper = PaperHill()
    topt = Topt(paper)
    start, goal = (-1.0, 0.4), (1.2, 1.9)
    first = topt.solve(start, goal, TOPT_PRESETS["m1"])
    assert first.feasible
    problem = PlanningProblem(paper, start, goal, first.plan.goal_half_width)
    for max_iter, substituted in ((20, True), (4, False)):
        o = replace(TOPT_PRESETS["m2"], min_slope=0.0, max_slope=0.0, max_iter=max_iter)
        nlp, _ = topt.nlp(o)
        lbx, ubx = nlp.bounds(problem, o)
        guess = Guess(first.positions, first.velocities, first.powers, "m1")
        w0 = np.clip(nlp.pack(paper, guess, o), lbx, ubx)
        prm = nlp.parameters(o)
        out = solve_ipopt(topt, nlp, o, w0, lbx, ubx, prm)
        assert out.status is Status.ITERATION_LIMIT
        res = best_cost_iterate(out, nlp, w0, prm, first)
        if not substituted:
            assert out.best_feasible is None and res is out
            continue
        best = out.best_feasible
        assert best is not None
        assert max(violation_report(nlp, best, lbx, ubx, prm).values()) <= FEASIBILITY_TOL
        f0, fb = (float(nlp.f_obj(w, prm)[0]) for w in (w0, best))
        assert fb < f0
        assert res.status is first.status and np.array_equal(res.w, best)
        assert res.stats["cost_phase"]["objective_best"] == pytest.approx(fb)
        assert "best feasible iterate" in res.solver_status


def test_a_cost_phase_plan_whose_refinement_fails_leaves_the_feasibility_phase_s(
        hill: object, monkeypatch: pytest.MonkeyPatch) -> None:
    """A cost-phase plan that the executed robot does not follow is refined; where that
    refinement fails (Jacksboro m2 pair 7: IPOPT's iteration limit at 4 RK4 substeps), m2's
    plan is the feasibility phase's, which the robot follows, and not a failure."""
    from dataclasses import replace

    from convnav.topt import rough
    from convnav.topt.result import Status

    def cost(res: Any) -> bool:
        return bool(res.plan.meta["options"]["objective"] == "convergent")

    original = rough.refine_until_followed

    def refine(res: Any, *args: Any, **kwargs: Any) -> Any:
        if cost(res) and res.feasible:
            return replace(res, status=Status.ITERATION_LIMIT,
                           solver_status="Maximum_Iterations_Exceeded (stand-in)")
        return original(res, *args, **kwargs)

    monkeypatch.setattr(rough, "followed", lambda res: not cost(res))
    monkeypatch.setattr(rough, "refine_until_followed", refine)
    res = Topt(hill).solve(START, NEAR, TOPT_PRESETS["m2"], method="m2")  # type: ignore[arg-type]
    assert res.feasible, res.solver_status
    assert res.plan.meta["options"]["objective"] == "shortest"
    assert res.stats["cost_phase"]["status"] == "iteration_limit", res.solver_status
    assert "was refined" in res.solver_status and "feasibility phase's" in res.solver_status


def test_a_failed_solve_on_rough_ground_is_retried_from_a_b_rrt_plan(hill: object) -> None:
    """On ground that can be flat, a T-OPT solve that fails is solved again from B-RRT's
    plan (same seed); on the paper hill no retry runs. The first solve is made to fail by
    an iteration budget of 1, which only the solve without a guess gets (with IPOPT's
    filter bound on rough ground, its second iterate already meets every constraint)."""
    from dataclasses import replace

    from convnav.hill import PaperHill
    from convnav.methods import solve_topt
    from convnav.topt.result import Status

    class FirstFails:
        def __init__(self, h: object) -> None:
            self.inner = Topt(h)  # type: ignore[arg-type]
            self.hill = self.inner.hill
            self.inits: list[object] = []

        def solve(self, start: object, goal: object, options: ToptOptions,
                  **kw: object) -> object:
            self.inits.append(kw.get("init"))
            if kw.get("init") is None:
                options = replace(options, max_iter=1)
            return self.inner.solve(start, goal, options, **kw)  # type: ignore[arg-type]

    solver = FirstFails(hill)
    res, info = solve_topt(solver, START, NEAR, TOPT_PRESETS["m1"], seed=0, method="m1")
    assert info["fallback"] == "b-rrt" and info["rrt_found"]
    assert info["first_status"] == Status.ITERATION_LIMIT.value
    assert isinstance(solver.inits[1], Plan) and solver.inits[1].method == "m3"
    assert res.feasible, res.solver_status
    assert res.stats["earlier_solves"][0]["status"] == Status.ITERATION_LIMIT.value
    assert simulate(res.plan, hill, particles=3).goal_reached  # type: ignore[arg-type]
    paper = FirstFails(PaperHill())
    res, info = solve_topt(paper, (-1.0, 0.4), (1.2, 1.9), TOPT_PRESETS["m1"], method="m1")
    assert info == {} and not res.feasible and paper.inits == [None]


def test_a_plan_whose_executed_robot_misses_the_goal_is_a_failure(hill: object) -> None:
    """The last check on rough ground runs the user's simulator from the start: a result
    whose plan ends outside the goal square (here its last heading turned by 90 degrees) is
    a failure that says so; the solved plan passes unchanged."""
    from dataclasses import replace

    from convnav.topt.result import Status
    from convnav.topt.rough import executed_end_check

    res = Topt(hill).solve(START, GOAL, TOPT_PRESETS["m1"], method="m1")  # type: ignore[arg-type]
    assert res.feasible and executed_end_check(res, hill) is res  # type: ignore[arg-type]
    seg = res.plan.segments
    theta = seg.theta.copy()
    theta[-3:] += np.pi / 2
    bent = replace(res, plan=replace(res.plan, segments=replace(seg, theta=theta)))
    out = executed_end_check(bent, hill)  # type: ignore[arg-type]
    assert out.status is Status.FAILED and not out.feasible
    assert "outside the goal square" in out.solver_status or "stops" in out.solver_status


@pytest.fixture(scope="module")
def m3_found(hill: object) -> Any:
    """B-RRT m3's search on the small DEM (seed 0), shared by the checks' and the restart's
    tests, under a time limit that never binds, so that a loaded machine cannot change it."""
    from dataclasses import replace

    from convnav.planners.presets import RRT_PRESETS
    from convnav.planners.search import plan_rrt

    options = replace(RRT_PRESETS["m3"], time_limit=600.0)
    return plan_rrt(hill, START, NEAR, options, seed=0, method="m3")  # type: ignore[arg-type]


def test_a_b_rrt_path_whose_executed_robot_fails_is_not_found(hill: object,
                                                              m3_found: Any) -> None:
    """On rough ground B-RRT's found path is run through the user's simulator: a path that
    passes is returned as found; the same path bent off course (its last headings turned)
    is a failure that keeps it as ``rejected_plan`` (T-OPT's guess) and says why."""
    from dataclasses import replace

    from convnav.planners.executed import executed_check

    res = m3_found
    assert res.found and res.plan is not None and res.rejected_plan is None, res.reason
    assert simulate(res.plan, hill, particles=3).goal_reached  # type: ignore[arg-type]
    seg = res.plan.segments
    theta = seg.theta.copy()
    theta[-6:] += np.pi / 2
    bent = replace(res, plan=replace(res.plan, segments=replace(seg, theta=theta)))
    out = executed_check(hill, bent, 30.0)  # type: ignore[arg-type]
    assert not out.found and out.plan is None and out.rejected_plan is bent.plan
    assert "executed robot" in out.reason and "not checked" not in out.reason
    assert out.solve_time_s > res.solve_time_s


def test_the_executed_check_stops_at_the_search_time_limit(hill: object,
                                                          m3_found: Any) -> None:
    """The check runs within what the search left of its time limit: with none left, the
    path (which passes the check with time to spare) is kept but not found, the reason
    names the segment reached, and the time counted stays near the limit."""
    from convnav.planners.executed import executed_check

    res = m3_found
    assert res.found and res.plan is not None
    assert executed_check(hill, res, res.solve_time_s + 60.0).found  # type: ignore[arg-type]
    out = executed_check(hill, res, res.solve_time_s)  # type: ignore[arg-type]
    assert not out.found and out.plan is None and out.rejected_plan is res.plan
    assert "time budget exhausted" in out.reason and "segment 0 of" in out.reason
    assert out.solve_time_s < res.solve_time_s + 0.5


def test_b_rrt_searches_again_after_a_rejected_path(hill: object, m3_found: Any,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """A rejected path (here: the first one, by a check made to reject it) is searched for
    again with the same generator and what is left of the budgets: the second path is
    returned, the effort of both is counted, and the same seed gives the same result."""
    import convnav.planners.search as search
    from convnav.planners.presets import RRT_PRESETS

    real = search.executed_check
    calls: list[int] = []

    def reject_first(h: object, res: object, limit: float, reaim: bool = False) -> object:
        calls.append(1)
        out = real(h, res, limit, reaim)  # type: ignore[arg-type]
        if len(calls) == 1 and out.plan is not None:
            return search.replace(out, found=False, plan=None, rejected_plan=out.plan,
                                  reason="rejected for the test")
        return out

    # the fixture's options: a time limit that never binds
    options = search.replace(RRT_PRESETS["m3"], time_limit=600.0)
    plain = m3_found
    monkeypatch.setattr(search, "executed_check", reject_first)
    res = search.plan_rrt(hill, START, NEAR, options, seed=0, method="m3")  # type: ignore[arg-type]
    assert res.found and res.restarts == 1 and res.rejected_plan is None, res.reason
    assert res.iterations > plain.iterations and res.solve_time_s > plain.solve_time_s
    assert not np.array_equal(res.plan.segments.theta, plain.plan.segments.theta)
    calls.clear()
    again = search.plan_rrt(hill, START, NEAR, options, seed=0, method="m3")  # type: ignore[arg-type]
    assert again.found and again.plan is not None, again.reason
    np.testing.assert_array_equal(again.plan.segments.theta, res.plan.segments.theta)
    assert simulate(res.plan, hill, particles=3).goal_reached  # type: ignore[arg-type]


def test_b_rrt_grows_its_tree_on_without_the_segment_the_robot_could_not_follow(
        hill: object, monkeypatch: pytest.MonkeyPatch) -> None:
    """A path rejected at a known segment (here: the first path, at its third segment, by a
    check made to reject it) is searched for again on the same tree, without the node that
    segment reached and its subtree: the returned tree holds every other node of the first
    tree, in order, and none of the dropped ones; the new path does not pass through the
    dropped node; the same seed gives the same result."""
    import convnav.planners.search as search
    from convnav.planners.presets import RRT_PRESETS

    real = search.executed_check
    first: list[Any] = []

    def reject_first(h: object, res: Any, limit: float, reaim: bool = False) -> object:
        out = real(h, res, limit, reaim)  # type: ignore[arg-type]
        if not first and out.plan is not None:
            first.append(res)
            return search.replace(out, found=False, plan=None, rejected_plan=out.plan,
                                  reason="rejected for the test", failed_segment=2)
        return out

    options = search.replace(RRT_PRESETS["m3"], time_limit=600.0)
    monkeypatch.setattr(search, "executed_check", reject_first)
    res = search.plan_rrt(hill, START, NEAR, options, seed=0, method="m3",  # type: ignore[arg-type]
                          keep_tree=True)
    assert res.found and res.restarts == 1 and res.tree is not None, res.reason
    old = first[0].tree
    path = old.path_to(int(np.flatnonzero(np.all(
        np.abs(old.positions - np.array(NEAR)) <= first[0].plan.goal_half_width, axis=1))[0]))
    assert first[0].plan.waypoints.shape[0] == path.size  # the root, then each segment's end
    dropped = {int(path[3])}
    stack = [int(path[3])]
    while stack:
        stack.extend(old.children[stack.pop()])
        dropped.update(stack)
    kept = [j for j in range(old.size) if j not in dropped]
    np.testing.assert_array_equal(res.tree.positions[: len(kept)], old.positions[kept])
    assert res.tree.size > len(kept)  # grown on
    dropped_at = old.positions[sorted(dropped)]
    assert not np.any(np.all(np.isin(res.tree.positions, dropped_at), axis=1))
    assert not np.any(np.all(np.isin(res.plan.waypoints, old.positions[path[3]]), axis=1))
    first.clear()
    again = search.plan_rrt(hill, START, NEAR, options, seed=0, method="m3")  # type: ignore[arg-type]
    assert again.found and again.tree is None
    np.testing.assert_array_equal(again.plan.segments.theta, res.plan.segments.theta)
    assert simulate(res.plan, hill, particles=3).goal_reached  # type: ignore[arg-type]


def test_a_shortest_solve_cut_off_keeps_its_best_feasible_iterate_on_rough_ground(
        hill: object) -> None:
    """On ground that can be flat, the path term stopped at its iteration limit after
    passing a feasible iterate returns that iterate as a plan, status ``feasible`` (every
    constraint met, not proven optimal), whose executed robot ends in its goal square; cut
    off before any feasible iterate it stays ``iteration_limit``. On the paper hill the
    rule does not apply: a cut-off solve is never a plan there (this one has passed a
    feasible iterate, at iteration 5 of the 6 it needs)."""
    from dataclasses import replace

    from convnav.hill import PaperHill
    from convnav.topt.result import Status

    solver = Topt(hill)  # type: ignore[arg-type]
    full = solver.solve(START, GOAL, TOPT_PRESETS["m1"])
    assert full.status is Status.CONVERGED and full.iterations > 10
    cut = solver.solve(START, GOAL, replace(TOPT_PRESETS["m1"], max_iter=10))
    assert cut.status is Status.FEASIBLE and cut.feasible and not cut.converged
    assert "best feasible iterate" in cut.solver_status and cut.max_violation <= 1e-6
    assert cut.plan.meta["solve"]["feasible"] is True
    assert simulate(cut.plan, hill, particles=3).goal_reached  # type: ignore[arg-type]
    early = solver.solve(START, GOAL, replace(TOPT_PRESETS["m1"], max_iter=6))
    assert early.status is Status.ITERATION_LIMIT and not early.feasible
    paper = Topt(PaperHill()).solve((-1.5, 0.3), (1.2, 2.0),
                                    replace(TOPT_PRESETS["m1"], max_iter=5))
    assert paper.status is Status.ITERATION_LIMIT and not paper.feasible


def test_a_path_rejected_after_the_whole_time_limit_ends_the_search(
        hill: object, monkeypatch: pytest.MonkeyPatch) -> None:
    """A rejected path whose search and check used the whole time limit (or more: the
    check's last segment can end past it) ends the search as not found with the path kept,
    not in an error (seen in a T-OPT retry on the Jacksboro crop: `time_limit` must be > 0,
    got -0.013)."""
    import convnav.planners.search as search
    from convnav.planners.presets import RRT_PRESETS

    options = RRT_PRESETS["m3"]

    def over_time(h: object, res: object, limit: float, reaim: bool = False) -> object:
        return search.replace(res, found=False, plan=None, rejected_plan=res.plan,  # type: ignore[attr-defined]
                              reason="rejected for the test", solve_time_s=limit + 0.01)

    monkeypatch.setattr(search, "executed_check", over_time)
    res = search.plan_rrt(hill, START, NEAR, options, seed=0, method="m3")  # type: ignore[arg-type]
    assert not res.found and res.plan is None and res.rejected_plan is not None
    assert res.restarts == 0 and "rejected for the test" in res.reason


def _true_waypoints(h: Any, seg: Segments, start: tuple[float, float]) -> np.ndarray:
    """The accurate flow's segment ends under ``seg`` from ``start`` (rtol 1e-12)."""
    pts = [np.array(start)]
    for i in range(len(seg)):
        def f(_t: float, y: np.ndarray, i: int = i) -> np.ndarray:
            return power_field(h, y[None], seg.theta[i:i + 1], seg.p[i:i + 1],
                               seg.alpha[i:i + 1])[0]
        pts.append(solve_ivp(f, (0, float(seg.duration[i])), pts[-1], method="DOP853",
                             rtol=1e-12, atol=1e-12).y[:, -1])
    return np.array(pts)


def test_a_segment_that_only_comes_close_is_followed_from_where_it_ends(
        hill: object, monkeypatch: pytest.MonkeyPatch) -> None:
    """Newton switched off (NEWTON_STEPS = 0): controls a little off end near their
    waypoints (followed, not reached), and each next segment starts where the one before
    really ended; far off, the plan is not followed."""
    import convnav.reshoot as rs

    k = 4
    seg = Segments(theta=np.linspace(-0.3, 0.3, k), p=np.full(k, 1.2),
                   alpha=np.full(k, 0.05), duration=np.full(k, 40.0))
    wp = _true_waypoints(hill, seg, (30.0, 30.0))
    monkeypatch.setattr(rs, "NEWTON_STEPS", 0)
    near = reshoot(hill, Segments(theta=seg.theta + 0.002, p=seg.p, alpha=seg.alpha,  # type: ignore[arg-type]
                                  duration=seg.duration), wp)
    assert not near.reached and near.followed and 1e-4 < near.max_relative_miss < 0.05
    assert near.summary()["followed"] and near.starts is not None
    off_start = _true_waypoints(hill, Segments(theta=near.segments.theta[:1], p=seg.p[:1],
                                               alpha=seg.alpha[:1], duration=seg.duration[:1]),
                                (30.0, 30.0))[-1]
    assert np.linalg.norm(near.starts[1] - wp[1]) > 1e-3  # not the waypoint
    assert np.allclose(near.starts[1], off_start, atol=1e-6)  # where segment 0 ended
    far = reshoot(hill, Segments(theta=seg.theta + 0.3, p=seg.p, alpha=seg.alpha,  # type: ignore[arg-type]
                                 duration=seg.duration), wp)
    assert far.max_relative_miss > 0.05 and not far.followed


def test_the_mode_constraint_is_checked_where_the_executed_robot_starts(hill: object) -> None:
    """``violated_at_executed_starts`` against D_a and D_m of the executed field by central
    differences of ``power_field`` (per unit speed), at random starts and controls."""
    from convnav.reshoot import Reshoot
    from convnav.topt.problem import Mode
    from convnav.topt.rough import violated_at_executed_starts

    rng = np.random.default_rng(5)
    n = 40
    starts = rng.uniform(5.0, 35.0, (n, 2))
    seg = Segments(theta=rng.uniform(-np.pi, np.pi, n), p=rng.uniform(0.0, 2.0, n),
                   alpha=np.full(n, 0.05), duration=np.full(n, 40.0))
    fix = Reshoot(seg, 0.0, 0.0, 0.0, 0.0, True, starts=starts)

    def field(q: np.ndarray) -> np.ndarray:
        return power_field(hill, q, seg.theta, seg.p, seg.alpha)  # type: ignore[arg-type]

    h = 1e-5
    jac = np.stack([(field(starts + h * e) - field(starts - h * e)) / (2 * h)
                    for e in np.eye(2)], axis=-1)  # (n, 2, 2): d f_i / d x_j
    sym = 0.5 * (jac + np.swapaxes(jac, -1, -2)) / np.linalg.norm(field(starts), axis=-1)[
        :, None, None]
    d_a = 0.5 * np.trace(sym, axis1=-2, axis2=-1)
    d_m = np.linalg.eigvalsh(sym)[:, -1]
    assert (d_a > 0).any() and (d_a < 0).any() and (d_m < 0).any()
    for mode, d in ((Mode.DA, d_a), (Mode.DM, d_m)):
        first = int(np.flatnonzero(d >= 0)[0])
        assert violated_at_executed_starts(hill, fix, ToptOptions(mode=mode)) == first  # type: ignore[arg-type]
        keep = d < 0  # only the starts where the constraint holds
        ok = Reshoot(Segments(theta=seg.theta[keep], p=seg.p[keep], alpha=seg.alpha[keep],
                              duration=seg.duration[keep]), 0.0, 0.0, 0.0, 0.0, True,
                     starts=starts[keep])
        assert violated_at_executed_starts(hill, ok, ToptOptions(mode=mode)) is None  # type: ignore[arg-type]
    assert violated_at_executed_starts(hill, fix, ToptOptions()) is None  # type: ignore[arg-type]


def test_d_a_seeking_powers_keep_or_lower_d_a_at_the_guess(hill: object) -> None:
    """m8's feasibility guess on ground that can be flat: where the guess's p already meets
    D_a <= -margin it stays, elsewhere it becomes the bound with the lower D_a; D_a here by
    central differences of ``power_field`` with the controls that give the guess's
    velocity."""
    from convnav.topt.problem import Guess, Mode, da_seeking_powers

    rng = np.random.default_rng(11)
    n = 30
    pos = rng.uniform(5.0, 35.0, (n, 2))
    vel = rng.normal(0.0, 0.01, (n, 2))
    options = ToptOptions(mode=Mode.DA)
    guess = Guess(pos, vel, np.full(n, 1.0), "test")
    powers = da_seeking_powers(hill, guess, options)  # type: ignore[arg-type]

    def d_a(q: np.ndarray, v: np.ndarray, p: float) -> float:
        g = hill.gradient(q[None])[0]  # type: ignore[attr-defined]
        theta = np.arctan2(v[1], v[0]) - np.arctan2(g[1], g[0])
        alpha = np.linalg.norm(v) * np.linalg.norm(g) ** (p - 1.0)

        def f(x: np.ndarray) -> np.ndarray:
            return power_field(hill, x[None], np.array([theta]), np.array([p]),  # type: ignore[arg-type]
                               np.array([alpha]))[0]

        assert np.allclose(f(q), v, rtol=1e-9)
        h = 1e-5
        div = sum((f(q + h * e)[j] - f(q - h * e)[j]) / (2 * h) for j, e in enumerate(np.eye(2)))
        return 0.5 * float(div) / float(np.linalg.norm(v))

    changed = 0
    for i in range(n - 1):
        at_one, lo, hi = (d_a(pos[i], vel[i], p) for p in (1.0, 0.0, 2.0))
        if at_one <= -options.margin - 1e-6:
            assert powers[i] == 1.0
        elif at_one > -options.margin + 1e-6:
            assert powers[i] == (0.0 if lo <= hi else 2.0)
            changed += 1
    assert powers[-1] == 1.0 and 0 < changed < n - 1


def test_a_re_aimed_segment_breaking_d_a_gets_the_power_that_restores_it(hill: object) -> None:
    """``d_a_repair`` (m8 on rough ground): where D_a < 0 fails at a segment's start, the
    power it returns puts D_a there at -2 margin (D_a by central differences of
    ``power_field``); ``reshoot`` with it passes through every waypoint and meets D_a < 0
    at every executed start, where without it some start breaks it."""
    from convnav.topt.problem import Mode
    from convnav.topt.rough import d_a_repair, violated_at_executed_starts

    options = ToptOptions(mode=Mode.DA)
    repair = d_a_repair(hill, options)  # type: ignore[arg-type]
    assert repair is not None and d_a_repair(hill, ToptOptions()) is None  # type: ignore[arg-type]

    def d_a(z: np.ndarray, theta: float, p: float, alpha: float) -> float:
        def f(x: np.ndarray) -> np.ndarray:
            return power_field(hill, x[None], np.array([theta]), np.array([p]),  # type: ignore[arg-type]
                               np.array([alpha]))[0]
        h = 1e-5
        div = sum((f(z + h * e)[j] - f(z - h * e)[j]) / (2 * h) for j, e in enumerate(np.eye(2)))
        return 0.5 * float(div) / float(np.linalg.norm(f(z)))

    rng = np.random.default_rng(2)
    repaired = 0
    for _ in range(40):
        z, theta = rng.uniform(5.0, 35.0, 2), float(rng.uniform(-np.pi, np.pi))
        better = repair(z, theta, 1.0, 0.05)
        if d_a(z, theta, 1.0, 0.05) < -1e-6:
            assert better is None
        elif better is not None and 0.0 < better < 2.0:
            assert d_a(z, theta, better, 0.05) == pytest.approx(-2 * options.margin, abs=1e-5)
            repaired += 1
    assert repaired > 0

    k, rng = 8, np.random.default_rng(0)
    seg = Segments(theta=rng.uniform(-1.5, 1.5, k), p=np.full(k, 1.0),
                   alpha=np.full(k, 0.05), duration=np.full(k, 30.0))
    wp = _true_waypoints(hill, seg, (30.0, 30.0))
    plain = reshoot(hill, seg, wp)  # type: ignore[arg-type]
    assert violated_at_executed_starts(hill, plain, options) is not None  # type: ignore[arg-type]
    fixed = reshoot(hill, seg, wp, repair=repair)  # type: ignore[arg-type]
    assert fixed.reached and violated_at_executed_starts(hill, fixed, options) is None  # type: ignore[arg-type]
    assert not np.allclose(fixed.segments.p, 1.0)


def test_prepare_builds_every_shape_a_rough_solve_may_refine_to(hill: object) -> None:
    """``Topt.prepare`` builds both phases at 2, 4 and 8 RK4 substeps on rough ground (the
    paper hill: the one shape), so that no solve after it spends its time limit on builds."""
    from dataclasses import replace

    from convnav.discretization import Discretization
    from convnav.topt.problem import Objective
    from convnav.topt.warm import solve_shapes, with_slopes

    options = replace(TOPT_PRESETS["m2"], grid=Discretization(n=8, dt=TOPT_PRESETS["m2"].grid.dt))
    topt = Topt(hill)  # type: ignore[arg-type]
    shapes = solve_shapes(topt.work, with_slopes(topt.work, options))
    assert sorted((o.rk4_substeps, o.objective.value) for o in shapes) == sorted(
        (k, obj.value) for k in (2, 4, 8) for obj in (Objective.SHORTEST, options.objective))
    assert [o.shape_key for o in solve_shapes(Topt(hill_from_spec({"kind": "paper"})).work,
                                              options)] == [options.shape_key]
    built = topt.prepare(options)
    assert all(o.shape_key in topt._nlps for o in shapes)
    res = topt.solve(START, GOAL, options)
    assert res.feasible, res.solver_status
    # its NLPs and IPOPT's derivatives were built ahead: what is left is a solver object
    # for the limits the deadline gives (its derivatives cached on the NLP)
    assert res.build_time_s < 0.1 * built
    assert topt.prepare(options) < 0.1 * built  # built once


def test_ipopt_bounds_the_filter_s_violation_on_rough_ground_only(hill: object) -> None:
    """The paper hill's solves keep IPOPT's defaults (its tables stand); on a DEM the
    filter refuses iterates far more infeasible than the guess (``ROUGH_THETA_MAX_FACT``)."""
    from convnav.topt.ipopt import ROUGH_THETA_MAX_FACT, ipopt_options
    from convnav.topt.warm import with_slopes

    paper = with_slopes(Topt(hill_from_spec({"kind": "paper"})).work, TOPT_PRESETS["m1"])
    dem = with_slopes(Topt(hill).work, TOPT_PRESETS["m1"])  # type: ignore[arg-type]
    assert "ipopt.theta_max_fact" not in ipopt_options(paper)
    assert ipopt_options(dem)["ipopt.theta_max_fact"] == ROUGH_THETA_MAX_FACT


def test_a_constraint_that_is_not_a_number_is_an_infinite_violation() -> None:
    """IPOPT can stop where CasADi reports Inf in g (Invalid_Number_Detected); the report
    then names the block as infinitely violated, with no warning from inf - inf (pytest
    turns warnings into errors) and no NaN that a max would hide."""
    from types import SimpleNamespace

    from convnav.topt.nlp import violation_report

    nlp = SimpleNamespace(
        f_g=lambda w, prm: np.array([0.5, np.inf, np.nan, -2.0]),
        lbg=np.array([0.0, -np.inf, 0.0, -1.0]), ubg=np.array([1.0, np.inf, 1.0, 1.0]),
        blocks=[SimpleNamespace(name="a", start=0, stop=1),
                SimpleNamespace(name="b", start=1, stop=3),
                SimpleNamespace(name="c", start=3, stop=4)])
    w = np.zeros(2)
    out = violation_report(nlp, w, w - 1.0, w + 1.0, np.zeros(0))  # type: ignore[arg-type]
    assert out == {"a": 0.0, "b": np.inf, "c": 1.0, "bounds": 0.0}


def test_a_plan_that_re_aiming_breaks_is_solved_again_with_a_wider_margin() -> None:
    """A feasible plan whose D_a < 0 fails only where the executed robot starts a segment
    (every segment ran) is solved again from itself with ten times the margin, up to
    twice; a re-solve that fails keeps the plan's failure with both reasons, and a plan
    broken by flat ground (its segment did not run), or with no time left to run the
    re-solve, is not re-solved."""
    from dataclasses import replace

    from convnav.hill import PaperHill
    from convnav.topt import rough
    from convnav.topt.result import Status

    base = Topt(PaperHill()).solve((-1.0, 0.4), (1.2, 1.9), TOPT_PRESETS["m1"])
    assert base.feasible

    def fixed(followed: bool, miss: float = 1e-9) -> Any:
        return replace(base, stats={"reshoot": {"followed": followed, "max_miss": miss,
                                                "failed_at": None if followed else 3,
                                                "max_relative_miss": 0.0}})

    options = replace(TOPT_PRESETS["m8"], rk4_substeps=rough.MAX_RK4_SUBSTEPS)
    for holds_at, calls, ok in ((1e-2, [1e-2], True), (1e-1, [1e-2, 1e-1], True),
                                (1.0, [1e-2, 1e-1], False)):
        seen: list[float] = []

        def solve(o: Any, _g: Any, holds_at: float = holds_at, seen: list = seen) -> Any:
            seen.append(o.margin)
            return fixed(o.margin >= holds_at)

        res = rough.refine_until_followed(fixed(False), options, solve)
        assert seen == pytest.approx(calls)
        assert rough.followed(res) is ok and (res.status is Status.FAILED) is not ok
    seen.clear()
    res = rough.refine_until_followed(
        fixed(False), options, lambda o, g: seen.append(o.margin) or replace(
            base, status=Status.ITERATION_LIMIT, max_violation=1.0))
    assert seen == [pytest.approx(1e-2)] and res.status is Status.FAILED
    assert "D_a constraint fails" in res.solver_status or "da constraint" in res.solver_status
    assert "solved again with margin 0.01, it ended iteration_limit" in res.solver_status
    seen.clear()
    res = rough.refine_until_followed(fixed(False, miss=np.inf), options,
                                      lambda o, g: seen.append(o.margin) or fixed(True))
    assert seen == [] and res.status is Status.FAILED
    res = rough.refine_until_followed(fixed(False), options,
                                      lambda o, g: seen.append(o.margin) or fixed(True),
                                      lambda o: False)  # no time to run it
    assert seen == [] and "no time left to solve it again with margin 0.01" in res.solver_status


def _controls(hill: Any, q: np.ndarray, v: np.ndarray, p: float) -> tuple[float, float]:
    """(theta, alpha) of the controller whose velocity at q is v at power p."""
    g0 = hill.gradient(q)
    alpha = np.linalg.norm(v) / np.linalg.norm(g0) ** (1.0 - p)
    return float(np.arctan2(v[1], v[0]) - np.arctan2(g0[1], g0[0])), float(alpha)


def _fsal_estimate(hill: Any, q: np.ndarray, v: np.ndarray, p: float, dt: float,
                   n: int) -> tuple[np.ndarray, float]:
    """Segment i's RK4 end and its error estimate, in numpy from the hill's gradient: the
    controller alpha R(theta) fixed by the velocity v at q, then n RK4 steps, each step's
    estimate (h/6) |k4 - f(z_next)| (the embedded third-order pair), root-sum-squared."""
    theta, alpha = _controls(hill, q, v, p)

    def f(z: np.ndarray) -> np.ndarray:
        return np.asarray(power_field(hill, z, theta, p, alpha))

    h, z, total = dt / n, np.array(q, dtype=float), 0.0
    for _ in range(n):
        k1 = f(z)
        k2 = f(z + 0.5 * h * k1)
        k3 = f(z + 0.5 * h * k2)
        k4 = f(z + h * k3)
        z = z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        total += (h / 6.0 * np.linalg.norm(k4 - f(z))) ** 2
    return z, float(np.sqrt(total))


def test_the_shooting_s_error_estimate_is_the_embedded_pair_s(hill: object) -> None:
    """``substeps_with_error``: the states of ``formulas.rk4`` exactly, and the estimate of
    an independent numpy RK4; it falls as h^3.5 (each step's h^4, twice the steps), and
    it tracks the shooting's true error against an accurate integration."""
    import casadi as ca

    from convnav.symbolic import CellHillFunctions, HillFunctions, segment_substeps
    from convnav.symbolic import substeps_with_error as swe

    work, _ = working_hill(hill)  # type: ignore[arg-type]
    funs = HillFunctions(work)
    assert not isinstance(funs, CellHillFunctions)
    q, v = np.array([0.3, 0.45]), np.array([0.02, -0.05])
    qs, vs, ps = ca.SX.sym("q", 2), ca.SX.sym("v", 2), ca.SX.sym("p")
    for p in (0.0, 1.0, 2.0):
        ests = []
        for n in (4, 8):
            pts, err = swe(funs, qs, vs, ps, 1.0, n)
            old = segment_substeps(funs, qs, vs, ps, 1.0, n)
            fun = ca.Function("f", [qs, vs, ps], [pts[-1], old[-1], err])
            new_end, old_end, err2 = (np.asarray(x, dtype=float).ravel()
                                      for x in fun(q, v, p))
            end, est = _fsal_estimate(work, q, v, p, 1.0, n)
            assert np.array_equal(new_end, old_end)
            np.testing.assert_allclose(new_end, end, rtol=1e-12)
            np.testing.assert_allclose(float(np.sqrt(err2[0])), est, rtol=1e-9)
            ests.append(est)
        assert 6.0 < ests[0] / ests[1] < 20.0  # 2^3.5 = 11.3
        theta, alpha = _controls(work, q, v, p)
        acc = solve_ivp(lambda t, z, c=(theta, p, alpha): power_field(work, z, *c),
                        (0.0, 1.0), q, rtol=1e-12, atol=1e-14).y[:, -1]
        true = np.linalg.norm(_fsal_estimate(work, q, v, p, 1.0, 4)[0] - acc)
        assert 0.1 * true < ests[0] < 100.0 * true  # an estimate of the right size


def test_the_shooting_s_error_is_bounded_on_rough_ground_only(hill: object) -> None:
    """On ground that can be flat, under a contraction constraint, every segment's
    estimate is held under ``step_error`` (STEP_ERROR unless given); without a constraint
    and on the paper hill there is no such block. A bound far below
    what the unbounded solve reaches is met by the solve that has it."""
    from dataclasses import replace

    from convnav.discretization import Discretization
    from convnav.topt.warm import STEP_ERROR, with_slopes

    options = replace(TOPT_PRESETS["m8"], grid=Discretization(n=8, dt=TOPT_PRESETS["m8"].grid.dt))
    topt = Topt(hill)  # type: ignore[arg-type]
    assert with_slopes(topt.work, options).step_error == STEP_ERROR
    assert with_slopes(topt.work, TOPT_PRESETS["m2"]).step_error == 0.0  # no constraint
    paper = Topt(hill_from_spec({"kind": "paper"}))
    assert with_slopes(paper.work, options).step_error == 0.0
    assert "step_error" not in [b.name for b in paper.nlp(with_slopes(paper.work, options))[0]
                                .blocks]

    def largest(res: Any) -> float:
        pos = res.positions / topt.scale  # plan units -> the NLP's map units
        vel = res.velocities / topt.scale
        n = res.plan.meta["options"]["rk4_substeps"]  # 2 unless refined
        return max(_fsal_estimate(topt.work, pos[i], vel[i], res.powers[i],
                                  options.grid.dt, n)[1] for i in range(len(pos) - 1))

    free = topt.solve(START, GOAL, replace(options, step_error=0.0))
    assert free.feasible, free.solver_status
    tight = 0.5 * largest(free)
    bounded = topt.solve(START, GOAL, replace(options, step_error=tight))
    assert bounded.feasible, bounded.solver_status
    assert "step_error" in bounded.violations
    assert largest(bounded) <= tight * (1.0 + 1e-6)


def test_the_feasibility_phase_stops_at_its_first_feasible_iterate(hill: object) -> None:
    """Under a contraction constraint on ground that can be flat, a solve of the path term
    alone ends at its first iterate that meets every constraint (``stop_when_feasible``):
    fewer iterations than the full solve, the plan that iterate, every constraint met; off
    without a constraint and on the paper hill."""
    from dataclasses import replace

    from convnav.discretization import Discretization
    from convnav.topt.problem import Objective
    from convnav.topt.result import FEASIBILITY_TOL
    from convnav.topt.warm import with_slopes

    options = replace(TOPT_PRESETS["m8"], grid=Discretization(n=8, dt=TOPT_PRESETS["m8"].grid.dt))
    topt = Topt(hill)  # type: ignore[arg-type]
    assert with_slopes(topt.work, options).stop_when_feasible is True
    assert with_slopes(topt.work, TOPT_PRESETS["m2"]).stop_when_feasible is False
    assert with_slopes(topt.work, replace(options, stop_when_feasible=False)
                       ).stop_when_feasible is False
    paper = Topt(hill_from_spec({"kind": "paper"}))
    assert with_slopes(paper.work, options).stop_when_feasible is False
    phase1 = replace(options, objective=Objective.SHORTEST)
    full = topt.solve(START, GOAL, replace(phase1, stop_when_feasible=False))
    stopped = topt.solve(START, GOAL, phase1)
    assert full.feasible and stopped.feasible, (full.solver_status, stopped.solver_status)
    assert "stopped at its first feasible iterate" in stopped.solver_status
    assert "User_Requested_Stop" not in full.solver_status
    assert stopped.iterations < full.iterations
    assert stopped.max_violation <= FEASIBILITY_TOL
    assert stopped.plan.meta["options"]["stop_when_feasible"] is True


def test_refinement_bounds_the_path_term_s_shooting_error(hill: object) -> None:
    """Finer shooting (``rough.finer_shooting``) doubles the RK4 substeps and, for the path
    term alone on ground that can be flat, adds the shooting's error bound that the
    constrained modes start with; m2's cost, m8's own bound and the paper hill are left as
    they are, and ``prepare`` builds the bounded shapes."""
    from dataclasses import replace

    from convnav.discretization import Discretization
    from convnav.topt.problem import Objective
    from convnav.topt.rough import finer_shooting
    from convnav.topt.warm import STEP_ERROR, solve_shapes, with_slopes

    work = Topt(hill).work  # type: ignore[arg-type]
    m1 = with_slopes(work, TOPT_PRESETS["m1"])
    assert m1.step_error is None  # the hill's: no bound at the first solve
    assert finer_shooting(with_slopes(work, replace(TOPT_PRESETS["m1"], step_error=0.0))
                          ).step_error == 0.0  # asked for: none, ever
    once = finer_shooting(m1)
    assert (once.rk4_substeps, once.step_error) == (4, STEP_ERROR)
    assert (finer_shooting(once).rk4_substeps, finer_shooting(once).step_error) == (
        8, STEP_ERROR)
    m2 = with_slopes(work, TOPT_PRESETS["m2"])
    assert (finer_shooting(m2).rk4_substeps, finer_shooting(m2).step_error) == (4, 0.0)
    assert finer_shooting(replace(m2, objective=Objective.SHORTEST)).step_error == 0.0
    m8 = with_slopes(work, replace(TOPT_PRESETS["m8"], step_error=1e-2))
    assert finer_shooting(m8).step_error == 1e-2
    paper = with_slopes(Topt(hill_from_spec({"kind": "paper"})).work, TOPT_PRESETS["m1"])
    assert finer_shooting(paper).step_error == 0.0
    options = replace(TOPT_PRESETS["m2"], grid=Discretization(n=8, dt=TOPT_PRESETS["m2"].grid.dt))
    shapes = solve_shapes(work, with_slopes(work, replace(options, objective=Objective.SHORTEST)))
    assert [(o.rk4_substeps, o.step_error) for o in shapes] == [
        (2, None), (4, STEP_ERROR), (8, STEP_ERROR)]
    # refinement itself goes through it: a plan never followed is solved at (4, bound),
    # then (8, bound); one followed after the first refinement stops there
    from convnav.hill import PaperHill
    from convnav.topt import rough

    base = Topt(PaperHill()).solve((-1.0, 0.4), (1.2, 1.9), TOPT_PRESETS["m1"])
    assert base.feasible

    def fixed(followed: bool) -> Any:
        return replace(base, stats={"reshoot": {"followed": followed, "max_miss": 1e-9,
                                                "failed_at": None if followed else 3,
                                                "max_relative_miss": 0.0}})

    for follows_at, calls in ((8, [(4, STEP_ERROR), (8, STEP_ERROR)]), (4, [(4, STEP_ERROR)])):
        seen: list[tuple[int, float | None]] = []

        def solve(o: Any, _g: Any, follows_at: int = follows_at,
                  seen: list = seen) -> Any:
            seen.append((o.rk4_substeps, o.step_error))
            return fixed(o.rk4_substeps >= follows_at)

        rough.refine_until_followed(fixed(False), m1, solve)
        assert seen == calls
