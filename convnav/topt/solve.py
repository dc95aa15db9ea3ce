"""Solving T-OPT: one entry point for the three backends, with NLPs built once and reused.

    solver = Topt(hill)                       # holds compiled NLPs, one per problem shape
    result = solver.solve(start, goal, options, backend="ipopt", init=None)

``init`` is None (the paper's straight line to the goal centre), a Plan (post-processing,
e.g. of an RRT result) or a Guess on the grid.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.contraction import certify, curvature_cells
from convnav.controller import clip_power
from convnav.errors import InvalidParameterError
from convnav.flat import min_slope, planning_slope
from convnav.hill import Hill
from convnav.plan import DEFAULT_GOAL_HALF_WIDTH, Plan
from convnav.planning import PlanningProblem
from convnav.reshoot import EXECUTION_FACTOR, reshoot
from convnav.scale import default_goal_half_width, working_hill
from convnav.symbolic import HillFunctions, cell_functions
from convnav.topt import rough
from convnav.topt.assess import proven_path
from convnav.topt.backend import Backend, BackendOutput
from convnav.topt.backends import REGISTRY
from convnav.topt.coarse import split_grid
from convnav.topt.codegen import codegen_dir
from convnav.topt.deadline import Clock
from convnav.topt.endpoint_solve import solve_endpoint
from convnav.topt.nlp import TERM_NAMES, ToptNlp, violation_report
from convnav.topt.presets import PHASE1_MAX_ITER
from convnav.topt.problem import (
    Guess,
    Mode,
    Objective,
    ToptOptions,
    cell_map_guess,
    contraction_seeking_powers,
    crosses_bounds,
    da_seeking_powers,
    guess_from_plan,
    impossible_start,
    options_summary,
    straight_line_guess,
    terrain_guess,
)
from convnav.topt.result import FEASIBILITY_TOL, Status, ToptResult, solve_summary, with_effort
from convnav.topt.shared import shared_nlps
from convnav.topt.units import init_in_map_units, result_in_plan_units
from convnav.topt.warm import prepare, with_slopes
from convnav.waypoints import segments_from_waypoints

BACKENDS = tuple(REGISTRY)


class Topt:
    """T-OPT on one hill. Compiled problems are cached by shape and reused across solves.
    ``codegen``: a directory for IPOPT's problem functions compiled to C (default: the
    environment variable CONVNAV_TOPT_CODEGEN, else off; ``convnav.topt.codegen``)."""

    def __init__(self, hill: Hill, codegen: str | Path | None = None) -> None:
        self.hill = hill
        # the hill the NLPs are built on: the map in map units (convnav.scale)
        self.work, self.scale = working_hill(hill)
        self.codegen_dir = codegen_dir(codegen)
        self._funs: HillFunctions | None = None
        self._nlps = shared_nlps(hill)  # per hill object and process
        self._solvers: dict[tuple[object, ...], Any] = {}
        self._clock = Clock()  # the deadline of the solve in progress (convnav.topt.deadline)

    def nlp(self, options: ToptOptions) -> tuple[ToptNlp, float]:
        """The NLP for this shape, and the seconds spent building it now (0 if cached)."""
        key = options.shape_key
        if key in self._nlps:
            return self._nlps[key], 0.0
        t = time.perf_counter()
        if self._funs is None:
            self._funs = HillFunctions(self.work)
        nlp = ToptNlp(self._funs if options.objective is Objective.ENDPOINT  # by cell on grids
                      else cell_functions(self.work) or self._funs, options)
        self._nlps[key] = nlp
        return nlp, self._clock.built(time.perf_counter() - t, options)

    def prepare(self, options: ToptOptions | None = None, backend: str = "ipopt") -> float:
        """Build now, outside any solve's limit, what solves with ``options`` may build on
        this hill (``warm``; on the grid given: a pair's is ``coarse.split_grid``'s); seconds."""
        return prepare(self, options or ToptOptions(), backend)

    def forget(self) -> None:
        """Drop every problem built on this hill in this process (memory: ``prepare``)."""
        self._nlps.clear()
        self._solvers.clear()

    def _affords(self, options: ToptOptions) -> bool:  # time left to build and run it?
        return self._clock.affords(options, options.shape_key in self._nlps)

    def cached_solver(self, key: tuple[object, ...], build: Callable[[], Any]) -> tuple[Any, float]:
        """A backend's compiled solver object, built on first use, and the seconds spent
        building it in this call (0 when it was cached)."""
        if key in self._solvers:
            return self._solvers[key], 0.0
        t = time.perf_counter()
        self._solvers[key] = build()
        return self._solvers[key], time.perf_counter() - t

    def solve(self, start: ArrayLike, goal: ArrayLike, options: ToptOptions | None = None, *,
              backend: str = "ipopt", init: Plan | Guess | None = None,
              method: str | None = None, goal_half_width: float | None = None) -> ToptResult:
        """Solve one T-OPT problem from ``start`` to the goal square of half width
        ``goal_half_width`` (plan units; default ``default_goal_half_width``) around
        ``goal``. Never raises for an infeasible problem: the result's status says what
        happened. Raises InvalidParameterError for bad input. On a map that is not the
        paper's size the problem is solved in map units (``convnav.scale``)."""
        eta = default_goal_half_width(self.hill) if goal_half_width is None else goal_half_width
        PlanningProblem(self.hill, start, goal, eta)  # checked in the user's units
        s = self.scale
        options = split_grid(self.hill, start, goal, options or ToptOptions())  # coarse rasters
        # on rough ground the re-aiming after the last run and the executed-end check follow
        reserve = rough.FINISH_RESERVE if planning_slope(self.work) else 0.0
        with self._clock.running(options.time_limit, reserve):
            res = self._solve(np.asarray(start, dtype=float) / s,
                              np.asarray(goal, dtype=float) / s, options, backend=backend,
                              method=method, goal_half_width=eta / s,
                              init=init_in_map_units(init, s, self.work.spec()))
        res = result_in_plan_units(res, s, self.hill.spec())
        if planning_slope(self.work):  # rough terrain: the user's simulator must agree
            res = rough.executed_end_check(res, self.hill)
        return res

    def _solve(
        self,
        start: ArrayLike,
        goal: ArrayLike,
        options: ToptOptions | None = None,
        *,
        backend: str = "ipopt",
        init: Plan | Guess | None = None,
        method: str | None = None,
        goal_half_width: float = DEFAULT_GOAL_HALF_WIDTH,
    ) -> ToptResult:
        """``solve`` in map units, on ``self.work``."""
        options = with_slopes(self.work, options or ToptOptions())
        if options.objective is Objective.ENDPOINT and init is None:
            return solve_endpoint(self, start, goal, options, backend, method,
                                  goal_half_width)
        if backend not in BACKENDS:
            raise InvalidParameterError(f"`backend` must be one of {list(BACKENDS)}, "
                                        f"got {backend!r}")
        problem = PlanningProblem(self.work, start, goal, goal_half_width)
        if not options.goal_tolerance < problem.goal_half_width:
            raise InvalidParameterError(
                f"`goal_tolerance` must be < the goal half width {problem.goal_half_width}, "
                f"got {options.goal_tolerance!r}")
        q0 = problem.start
        if init is None:
            guess = straight_line_guess(problem, options)
            if crosses_bounds(self.work, guess.positions, options):
                guess = terrain_guess(self.work, problem, options) or guess
        elif isinstance(init, Plan):
            guess = guess_from_plan(init, self.work, options)
        elif isinstance(init, Guess):
            guess = init
        else:
            raise InvalidParameterError(f"`init` must be a Plan or a Guess, got {init!r}")
        if guess.positions.shape != (options.grid.n, 2):
            raise InvalidParameterError(
                f"`init` has {guess.positions.shape[0]} waypoints, the grid has {options.grid.n}"
            )
        guess = Guess(np.vstack([q0, guess.positions[1:]]), guess.velocities, guess.powers,
                      guess.source)
        if options.path_wise:
            t0 = time.perf_counter()
            cells = curvature_cells(self.work)  # cached per hill: built once per process
            t1 = time.perf_counter()
            cert = certify(self.work, q0, problem.goal, problem.goal_half_width,
                           options.p_bounds, cells)
            if cert is not None:
                return replace(
                    self._solve_once(problem, options, backend, guess, method,
                                     skip=(Status.INFEASIBLE, cert.status_text),
                                     extra_time=(time.perf_counter() - t1, t1 - t0)),
                    certificate=cert)
            if init is None:
                guess = cell_map_guess(self.work, problem, options, cells) or guess
            before = time.perf_counter() - t1  # the check and the guess are solve time
        else:
            reason = impossible_start(self.work, q0, options)
            if reason is not None:
                return self._solve_once(problem, options, backend, guess, method,
                                        skip=(Status.INFEASIBLE, reason))
            before = 0.0
        if options.objective is not Objective.SHORTEST and (
                options.mode is Mode.DM or planning_slope(self.work)):
            res = self._solve_two_phase(problem, options, backend, guess, method)
        else:
            res = self._solve_once(problem, options, backend, guess, method)
            if res.status is Status.INFEASIBLE and res.max_violation <= FEASIBILITY_TOL:
                res = self._from_feasible_point(problem, options, backend, res, method)
        res = replace(res, solve_time_s=res.solve_time_s + before)
        res = rough.refine_until_followed(
            res, options, lambda o, g: self._solve_once(problem, o, backend, g, method),
            self._affords)
        return proven_path(res, options, self.work)

    def _from_feasible_point(self, problem: PlanningProblem, options: ToptOptions,
                             backend: str, claimed: ToptResult,
                             method: str | None) -> ToptResult:
        """A solver that declares the problem infeasible at an iterate meeting every
        constraint has proved nothing (IPOPT's restoration phase can stop so): solve once
        more from that iterate. Seen on 1 of 200 m2 pairs (trial 52: violation 1.8e-12 at
        "Infeasible_Problem_Detected"; converged from its own iterate); the claim stays in
        ``stats["earlier_solves"]``, its effort counted."""
        point = Guess(claimed.positions, claimed.velocities, claimed.powers,
                      "feasible iterate of a claimed infeasibility")
        again = self._solve_once(problem, options, backend, point, method)
        return with_effort(again, [claimed])

    def _solve_two_phase(
        self, problem: PlanningProblem, options: ToptOptions, backend: str, guess: Guess,
        method: str | None,
    ) -> ToptResult:
        """D_m < 0, and every mode on ground that can be flat (grids, DEMs): first find a
        feasible path (the path term alone under the same constraints; under D_m < 0 with p
        at the contraction-seeking side of 1), then minimize the full cost from it. From
        the straight line IPOPT rarely converges on these (D_m < 0: 0 of 12 pairs at 1000
        iterations, two phases: 3 of 20; the Jacksboro DEM: docs/hills.md).

        Under the path-wise rule the feasibility phase gets at most PHASE1_MAX_ITER
        iterations (over the 200 trials every one that converged did so within 262); the
        waypoint rule keeps ``max_iter`` (18 successes of 200 with the cap, 23 without).
        A feasibility path the executed robot does not follow is refined first
        (``refine_until_followed``), and the cost phase uses its finer shooting; so is a
        cost-phase plan. When the cost phase then fails from a feasible point, or its plan's
        refinement does, the result is its best feasible iterate (``best_cost_iterate``) or
        else the feasibility phase's plan (the path term alone), with ``solver_status`` and
        ``stats["cost_phase"]`` saying so (Jacksboro m2 pair 7: the cost phase converged,
        its refinement reached IPOPT's iteration limit, and m2 had failed)."""
        if options.mode is Mode.DM:
            guess = Guess(guess.positions, guess.velocities,
                          contraction_seeking_powers(self.work, guess.positions, options),
                          f"{guess.source}_dm_powers")
        elif options.mode is Mode.DA and planning_slope(self.work):
            guess = Guess(guess.positions, guess.velocities,
                          da_seeking_powers(self.work, guess, options),
                          f"{guess.source}_da_powers")
        cap = min(options.max_iter, PHASE1_MAX_ITER) if options.path_wise else options.max_iter
        phase1 = replace(options, objective=Objective.SHORTEST, max_iter=cap,
                         p_fixed=None if options.mode is not Mode.NONE
                         else clip_power(1.0, options.p_bounds))
        first = rough.refine_until_followed(
            self._solve_once(problem, phase1, backend, guess, method), phase1,
            lambda o, g: self._solve_once(problem, o, backend, g, method), self._affords)
        used = first.plan.meta["options"]  # finer shooting, a wider margin (rough.py)
        options = replace(options, rk4_substeps=used["rk4_substeps"], margin=used["margin"])
        found = Guess(first.positions, first.velocities, first.powers, "dm_feasibility_phase")
        skip = None
        if not first.feasible:
            # no feasible path: phase 1's ending (on the full problem where its NLP is built)
            status = Status.FAILED if first.status.usable else first.status
            skip = (status, f"feasibility phase ended {first.status.value}: "
                            f"{first.solver_status}")
        left = options.time_limit - rough.spent(first)
        if skip is None and left < rough.REFINE_MIN_TIME:
            skip = (Status.TIME_LIMIT, f"the feasibility phase used {rough.spent(first):.1f} "
                                       f"s of the {options.time_limit:g} s limit")
        if skip is None and first.feasible and not self._affords(options):  # not its build
            return replace(first, solver_status=f"{first.solver_status}; no time left to build "
                           "and run the cost phase, so the plan is the feasibility phase's")
        if skip is not None and not first.feasible and options.shape_key not in self._nlps:
            # not worth an NLP build (6-26 s on a DEM) only to evaluate it on the full cost
            return replace(first, status=skip[0], solver_status=f"{skip[1]} (the cost phase's "
                           "NLP was not built for it: the figures are the feasibility phase's)")
        second = self._solve_once(  # what is left of the limit and deadline (``within``)
            problem, replace(options, time_limit=rough.time_left(
                options.time_limit, rough.spent(first))),
            backend, found, method, skip=skip, phase1=first)
        refined = first.feasible and second.feasible and not rough.followed(second)
        if refined:  # here, so that a refinement that fails leaves the feasibility phase's plan
            second = rough.refine_until_followed(second, options, lambda o, g: self._solve_once(
                problem, o, backend, g, method), self._affords)
        best = second.stats.get("cost_phase")  # its best feasible iterate (rough.py)
        late = bool(second.stats.get("reshoot", {}).get("out_of_time"))
        if not first.feasible or (second.feasible and not late
                                  and (not best or rough.followed(second))):
            return second
        digest = {"status": second.status.value, "solver_status": second.solver_status,
                  "iterations": second.iterations - first.iterations,
                  "max_violation": second.max_violation, **(best or {})}
        return replace(
            first, iterations=second.iterations, solve_time_s=second.solve_time_s,
            build_time_s=second.build_time_s, stats={**first.stats, "cost_phase": digest},
            solver_status=f"{first.solver_status}; the cost phase ended "
                          f"{digest['status']}" + (" where its plan, not followed by the "
                          "executed robot, was refined" if refined else "") + (
                          " (the time limit ran out while "
                          "re-aiming it)" if late else " (its best feasible iterate is not "
                          "followed)" if best else "") + ", so the plan is the feasibility "
                          "phase's (path term only)")

    def _solve_once(
        self, problem: PlanningProblem, options: ToptOptions, backend: str, guess: Guess,
        method: str | None, *,
        skip: tuple[Status, str] | None = None, phase1: ToptResult | None = None,
        extra_time: tuple[float, float] = (0.0, 0.0),
    ) -> ToptResult:
        """One backend run from ``guess``. ``skip`` = (status, reason) reports the guess
        with that status instead of running; ``phase1`` adds a feasibility phase's effort;
        ``extra_time`` = (solve, build) seconds spent before (a certificate's check and the
        cell map's construction)."""
        nlp, build_time = self.nlp(options)
        build_time += extra_time[1]
        options, skip = self._clock.within(options, skip)
        lbx, ubx = nlp.bounds(problem, options)
        w0 = np.clip(nlp.pack(self.work, guess, options), lbx, ubx)
        prm = nlp.parameters(options)
        solve_time = extra_time[0]
        if skip is not None:
            out = BackendOutput(w=w0, status=skip[0], solver_status=skip[1], iterations=0,
                                stats={})
        else:
            run: Backend = REGISTRY[backend]
            t = time.perf_counter()
            out = run(self, nlp, options, w0, lbx, ubx, prm)
            solve_time = time.perf_counter() - t - out.build_time_s
            out = rough.best_iterate(out, nlp, w0, prm, phase1, options, self.work)
        build_time += out.build_time_s
        if phase1 is not None:
            digest = {"status": phase1.status.value, "iterations": phase1.iterations,
                      "solve_time_s": phase1.solve_time_s,
                      "max_violation": phase1.max_violation}
            out = replace(out, iterations=out.iterations + phase1.iterations,
                          stats={**out.stats, "phase1": digest})
            solve_time += phase1.solve_time_s
            build_time += phase1.build_time_s
        return self._result(nlp, out, problem, lbx, ubx, prm, w0, guess, options, backend,
                            solve_time, build_time, method)

    def _result(
        self, nlp: ToptNlp, out: BackendOutput, problem: PlanningProblem,
        lbx: NDArray[np.float64], ubx: NDArray[np.float64],
        prm: NDArray[np.float64], w0: NDArray[np.float64], guess: Guess,
        options: ToptOptions, backend: str, solve_time: float, build_time: float,
        method: str | None,
    ) -> ToptResult:
        w = out.w
        violations = violation_report(nlp, w, lbx, ubx, prm)
        init_viol = max(violation_report(nlp, w0, lbx, ubx, prm).values())
        terms = [float(t) for t in np.asarray(nlp.f_terms(w, prm)).ravel()]
        objective = float(np.asarray(nlp.f_obj(w, prm)[0]).item())
        init_obj = float(np.asarray(nlp.f_obj(w0, prm)[0]).item())
        pos, vel, powers = nlp.unpack(w)
        seg = segments_from_waypoints(self.work, pos, vel, powers, options.grid.dt)
        stats = out.stats
        if (planning_slope(self.work) and out.status.usable
                and max(violations.values()) <= FEASIBILITY_TOL):
            # rough terrain: the executed robot must pass through the optimized waypoints
            t = time.perf_counter()
            fix = reshoot(self.work, seg, pos, floor=EXECUTION_FACTOR * min_slope(self.work),
                          left=self._clock.left_to_finish,
                          repair=rough.d_a_repair(self.work, options))
            seg = fix.segments
            summary = fix.summary()
            if fix.followed:
                broken = rough.violated_at_executed_starts(self.work, fix, options)
                if broken is not None:
                    summary.update(followed=False, failed_at=broken)
            solve_time += self._clock.finished(time.perf_counter() - t)
            stats = {**stats, "reshoot": summary}
        term_map = dict(zip(TERM_NAMES, terms, strict=True))
        summary = solve_summary(out.status, out.solver_status, backend, objective, term_map,
                                violations, out.iterations, solve_time, build_time, init_obj,
                                init_viol, stats)
        meta = {"planner": "topt", "options": options_summary(options), "init": guess.source,
                "solve": summary}
        plan = Plan(
            hill=self.work.spec(), start=problem.start_point, goal=problem.goal_point,
            segments=seg, goal_half_width=problem.goal_half_width, waypoints=pos,
            method=method or f"topt-{options.mode.value}", meta=meta,
        )
        return ToptResult(
            status=out.status, solver_status=out.solver_status, backend=backend,
            objective=objective, terms=term_map, max_violation=max(violations.values()),
            violations=violations, iterations=out.iterations, solve_time_s=solve_time,
            build_time_s=build_time, plan=plan, positions=pos, velocities=vel, powers=powers,
            initial_objective=init_obj, initial_violation=init_viol, stats=stats,
        )
