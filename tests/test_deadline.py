"""One wall-clock deadline for a T-OPT method (convnav.topt.deadline): NLP builds, every
backend run and the retry from B-RRT all within the method's time limit."""

from __future__ import annotations

import time
from dataclasses import replace
from types import SimpleNamespace
from typing import Any

import pytest

from convnav.hill import PaperHill
from convnav.topt.deadline import MIN_RUN_S, capped_limit
from convnav.topt.presets import TOPT_PRESETS
from convnav.topt.result import Status
from convnav.topt.solve import Topt


def test_a_run_gets_what_is_left_in_whole_steps() -> None:
    assert capped_limit(60.0, 100.0) == 60.0
    assert capped_limit(60.0, 47.9) == 45.0
    assert capped_limit(60.0, 4.7) == 4.0
    assert capped_limit(60.0, MIN_RUN_S - 0.01) is None
    assert capped_limit(60.0, -3.0) is None
    assert capped_limit(2.0, 3.0) == 2.0


def test_a_slow_nlp_build_counts_against_the_time_limit(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """An NLP build that takes most of the limit leaves its solve too little to start: the
    result is ``time_limit`` and the whole call ends within the limit, where before the
    solve ran after the build with the whole limit again (here it converges in 0.1 s)."""
    solver = Topt(PaperHill())
    real = solver.nlp

    def slow(options: Any) -> Any:
        nlp, built = real(options)
        time.sleep(2.5)
        return nlp, built + 2.5

    pair = ((-1.5, 0.3), (1.2, 2.0))
    options = replace(TOPT_PRESETS["m1"], time_limit=3.0)
    assert solver.solve(*pair, options).converged  # builds it, unhurried
    monkeypatch.setattr(solver, "nlp", slow)
    t = time.perf_counter()
    res = solver.solve(*pair, options)
    assert time.perf_counter() - t < 3.0 + 0.5
    assert res.status is Status.TIME_LIMIT and res.iterations == 0
    assert "time limit ran out before this run" in res.solver_status
    # a limit that leaves time after the build: the solve runs, given what is left
    res = solver.solve(*pair, replace(options, time_limit=10.0))
    assert res.converged


def _tilted_plane() -> Any:
    """A small grid hill that can be flat (so T-OPT's retry from B-RRT applies)."""
    import numpy as np

    from convnav.grid_hill import GridHill

    xs, ys = np.meshgrid(np.linspace(0, 2, 11), np.linspace(0, 1, 6))
    return GridHill(0.3 * xs + 0.2 * ys, (0, 2), (0, 1))


def test_no_retry_from_b_rrt_starts_without_time_left(monkeypatch: pytest.MonkeyPatch
                                                      ) -> None:
    """On ground that can be flat a failed solve is retried from B-RRT's plan only with
    REFINE_MIN_TIME of the limit left; a first solve that used the limit ends the method,
    the search never starts, and the fallback says why."""
    import convnav.planners.search as search
    from convnav.methods import solve_topt

    def never(*_a: Any, **_k: Any) -> Any:
        raise AssertionError("the search ran")

    monkeypatch.setattr(search, "plan_rrt", never)
    hill = _tilted_plane()

    class UsesItAll:
        def __init__(self) -> None:
            self.hill = hill

        def solve(self, start: Any, goal: Any, options: Any, **kw: Any) -> Any:
            time.sleep(options.time_limit - 1.0)
            return SimpleNamespace(feasible=False, certificate=None,
                                   status=Status.ITERATION_LIMIT)

    options = replace(TOPT_PRESETS["m1"], time_limit=2.0)
    res, info = solve_topt(UsesItAll(), (0.2, 0.2), (1.5, 0.8), options, method="m1")
    assert res.status is Status.ITERATION_LIMIT
    assert info["fallback"] == "b-rrt" and "left of the 2 s limit" in info["fallback_skipped"]


def test_a_fallback_plan_that_cannot_be_replayed_as_a_guess_is_reported_not_raised(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The retry replays the search's plan to build its guess; where that replay stops on
    flat ground (SimulationError), the first solve's result stands and the fallback says
    why, instead of the error ending the trial (the 180 m crop's m2 pair 6, once)."""
    import convnav.planners.search as search
    from convnav.errors import SimulationError
    from convnav.methods import solve_topt

    monkeypatch.setattr(search, "plan_rrt", lambda *_a, **_k: SimpleNamespace(
        solve_time_s=0.1, found=True, plan=object(), rejected_plan=None))
    hill = _tilted_plane()

    class StopsOnTheGuess:
        def __init__(self) -> None:
            self.hill = hill

        def solve(self, start: Any, goal: Any, options: Any, **kw: Any) -> Any:
            if kw.get("init") is not None:
                raise SimulationError("segment 3: the nominal robot reaches flat ground")
            return SimpleNamespace(feasible=False, certificate=None, status=Status.FAILED)

    res, info = solve_topt(StopsOnTheGuess(), (0.2, 0.2), (1.5, 0.8), TOPT_PRESETS["m1"],
                           method="m1")
    assert res.status is Status.FAILED and info["rrt_found"]
    assert "could not be replayed" in info["fallback_skipped"]
    assert "segment 3" in info["fallback_skipped"]


def test_a_refinement_whose_nlp_build_would_outlast_the_deadline_is_not_started() -> None:
    """The clock predicts a build from the slowest so far per waypoint and substep; finer
    shooting that it cannot afford is not started, and the failure says so."""
    from convnav.topt import rough
    from convnav.topt.deadline import Clock

    options = TOPT_PRESETS["m1"]
    clock = Clock()
    units = options.grid.n * options.rk4_substeps ** 2
    assert clock.built(0.01 * units, options) == 0.01 * units  # 0.01 s per unit
    finer = replace(options, rk4_substeps=2 * options.rk4_substeps)
    assert clock.affords(finer, cached=False)  # no deadline open
    with clock.running(0.03 * units):
        assert not clock.affords(finer, cached=False)  # predicted: 4x the build
        assert clock.affords(finer, cached=True) and clock.affords(options, cached=False)

    res = Topt(PaperHill()).solve((-1.5, 0.3), (1.2, 2.0), options)
    assert res.converged
    unfollowed = replace(res, stats={**res.stats, "reshoot": {"reached": False,
                                                             "max_miss": 0.1, "failed_at": 3}})

    def never(o: Any, g: Any) -> Any:
        raise AssertionError("a refinement ran")

    out = rough.refine_until_followed(unfollowed, options, never, lambda o: False)
    assert out.status is Status.FAILED and "no time left to build and solve" in out.solver_status
    ran: list[int] = []
    rough.refine_until_followed(unfollowed, options,
                                lambda o, g: ran.append(o.rk4_substeps) or res, lambda o: True)
    assert ran == [2 * options.rk4_substeps]


def test_runs_leave_room_for_the_re_aiming_and_it_stops_at_the_deadline() -> None:
    """On rough ground a run is followed by re-aiming its segments: the clock gives a run
    what is left less FINISH_FACTOR times the slowest re-aiming so far, and the re-aiming
    itself stops before its next segment once the deadline has passed, saying so; the
    plan is then a time-limit failure, not one blamed on the ground."""
    import numpy as np

    from convnav.grid_hill import GridHill
    from convnav.plan import Segments
    from convnav.reshoot import reshoot
    from convnav.topt import rough
    from convnav.topt.deadline import END_CHECK_S, FINISH_FACTOR, Clock

    options = TOPT_PRESETS["m1"]
    clock = Clock()
    with clock.running(36.0, reserve=6.0):
        assert clock.within(options, None)[0].time_limit == 25.0
        clock.finished(4.0)
        # 30 s less 1.5 x 4 s of predicted re-aiming, in whole 5 s steps
        assert FINISH_FACTOR == 1.5 and clock.within(options, None)[0].time_limit == 20.0
        # the re-aiming may use the reserve but the end check's part of it
        assert 33.0 < clock.left_to_finish() <= 30.0 + 6.0 - END_CHECK_S
    assert clock.finish_s == 0.0 and clock.left_to_finish() == np.inf  # each solve its own

    xs, ys = np.meshgrid(np.linspace(0, 2, 11), np.linspace(0, 1, 6))
    hill = GridHill(0.3 * xs + 0.2 * ys + 0.1 * xs * ys, (0, 2), (0, 1))
    seg = Segments(theta=np.zeros(4), p=np.ones(4), alpha=np.full(4, 0.05),
                   duration=np.full(4, 1.0))
    pos = np.array([[0.2, 0.2], [0.25, 0.24], [0.3, 0.28], [0.35, 0.32], [0.4, 0.36]])
    free = reshoot(hill, seg, pos, left=lambda: np.inf)
    assert free == reshoot(hill, seg, pos) and not free.out_of_time
    calls: list[int] = []

    def two_segments() -> float:  # time for two segments, then none
        calls.append(1)
        return 1.0 if len(calls) <= 2 else -1.0

    late = reshoot(hill, seg, pos, left=two_segments)
    assert late.out_of_time and late.failed_at == 2 and not late.reached
    np.testing.assert_array_equal(late.segments.theta[2:], seg.theta[2:])  # left as they were

    res = Topt(PaperHill()).solve((-1.5, 0.3), (1.2, 2.0), options)
    cut = replace(res, stats={**res.stats, "reshoot": late.summary()})
    out = rough.refine_until_followed(cut, options, lambda o, g: res, lambda o: False)
    assert out.status is Status.TIME_LIMIT
    assert "time limit ran out while re-aiming segment 2" in out.solver_status


def test_a_failed_feasibility_phase_does_not_build_the_cost_phase() -> None:
    """Two phases (m5, and every mode on DEMs): when the feasibility phase finds no
    feasible path, the cost phase's NLP (6-26 s to build on a DEM) is not built only to
    evaluate that failure on the full cost; the result is the feasibility phase's, with
    its status. Once that NLP is built, the failure is evaluated on it as before."""
    solver = Topt(PaperHill())
    solver._nlps = {}  # its own: NLPs are shared by equal hills, and other tests build m5's
    starved = replace(TOPT_PRESETS["m5"], max_iter=2)
    pair = ((1.520392485216279, 0.5569785888211304), (1.249341592445016, 0.7045702658368145))
    res = solver.solve(*pair, starved)  # experiment trial 87: m5 solves it
    assert not res.feasible and res.status is Status.ITERATION_LIMIT
    assert "cost phase's NLP was not built" in res.solver_status
    assert starved.shape_key not in solver._nlps and len(solver._nlps) == 1
    assert solver.solve(*pair, TOPT_PRESETS["m5"]).converged  # builds both
    again = solver.solve(*pair, starved)
    assert not again.feasible and "was not built" not in again.solver_status
