"""The paper's 11 methods (sec. 3.1), plus the straight-line baseline, behind one call.

| name | paper method | planner |
|---|---|---|
| m1 | 1 T-OPT shortest | T-OPT, path term only, p = 1 |
| m2 | 2 T-OPT uncon | T-OPT cost (19), p in [0, 2] |
| m3 | 3 B-RRT | RRT, bias 1.5 |
| m4 | 4 B-RRT* | RRT*, bias 1.5 |
| m5 | 5 T-OPT D_m < 0 | T-OPT, (22) |
| m6 | 6 CR-RRT D_m < 0 | RRT, (22) |
| m7 | 7 CR-RRT* D_m < 0 | RRT*, (22) |
| m8 | 8 T-OPT D_a < 0 | T-OPT, (23), p in [0, 2] |
| m9 | 9 T-OPT D_a < 0, p = 1 | T-OPT, (23), p = 1 |
| m10 | 10 CR-RRT D_a < 0 | RRT, (23) |
| m11 | 11 CR-RRT* D_a < 0 | RRT*, (23) |
| straight | - | straight line to the goal centre, p = 1 |
| m3s | (sec. 4's conjecture) | B-RRT smoothed: m3's plan (same seed) as T-OPT m2's guess |
| m5w, m6w, m7w | 5, 6, 7 as the paper checked them | D_m < 0 at waypoints / nodes only |
| m2e, m8e | (beyond the paper) | T-OPT m2 / m8 with the end-point spread objective |
| m4b, m7b, m11b | 4, 7, 11 as we read sec. 2.5 | RRT*, biased extension, no rewiring |

m5, m6 and m7 require D_m < 0 along the whole executed path, and stop at once with a
curvature certificate when the goal lies in another curvature cell (``convnav.contraction``).

The parameters of each are those of :mod:`convnav.topt.presets` and
:mod:`convnav.planners.presets`. :func:`plan_method` runs one and returns a
:class:`MethodOutcome`: the plan when one was found, and the planner's status and
statistics either way.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from numpy.typing import ArrayLike

from convnav.errors import InvalidParameterError, SimulationError
from convnav.hill import Hill
from convnav.plan import Plan
from convnav.planners.presets import RRT_DESCRIPTIONS, RRT_PRESETS
from convnav.planners.rrt import Constraint
from convnav.topt.presets import TOPT_DESCRIPTIONS, TOPT_PRESETS

METHODS: tuple[str, ...] = tuple(f"m{i}" for i in range(1, 12))
# Beyond the paper, not part of "all": m3s, the paper's waypoint-only D_m variants, the
# end-point objective, and RRT* in one reading of sec. 2.5 (m4b, m7b, m11b).
EXTRA_METHODS: tuple[str, ...] = ("m3s", "m5w", "m6w", "m7w", "m2e", "m8e", "m4b", "m7b",
                                  "m11b")
DESCRIPTIONS: dict[str, str] = {**TOPT_DESCRIPTIONS, **RRT_DESCRIPTIONS,
                                "m3s": "B-RRT smoothed by T-OPT (m3's plan as m2's guess)",
                                "straight": "straight line to the goal centre, p = 1"}
# Methods that reuse another's seed: m3s replans m3's search; the waypoint variants run the
# same random search as their path-wise method, so the pair differs only in the check;
# m4b, m7b and m11b draw from m4's, m7's and m11's seeds.
SEED_OF = {"m3s": "m3", "m5w": "m5", "m6w": "m6", "m7w": "m7", "m2e": "m2", "m8e": "m8",
           "m4b": "m4", "m7b": "m7", "m11b": "m11"}
# Variants whose paper row is their base method's: the paper ran its method 5 with the
# waypoint check, and its methods 4, 7 and 11 as m4b, m7b and m11b read them.
PAPER_ROW_OF = {"m5w": "m5", "m6w": "m6", "m7w": "m7", "m4b": "m4", "m7b": "m7", "m11b": "m11"}


def topt_preset(name: str) -> str | None:
    """The T-OPT preset that method ``name`` solves with (m3s: m2's, from B-RRT's plan), or
    None for a method without T-OPT."""
    preset = "m2" if name == "m3s" else name
    return preset if preset in TOPT_PRESETS else None


def paper_row(name: str) -> str:
    """The paper's method whose Table 1 and 2 figures ``name`` is compared with."""
    return PAPER_ROW_OF.get(name, name)


@dataclass(frozen=True)
class MethodOutcome:
    """What one planner run gave. ``status`` is the planner's own word ("found",
    "no path within budget: ...", a T-OPT status); ``plan`` is None unless ``success``."""

    method: str
    success: bool
    plan: Plan | None
    status: str
    time_s: float
    stats: dict[str, Any] = field(default_factory=dict)


KINDS = {"m1": "paper", "m2": "paper", "m3": "paper", "m4": "paper", "m5": "paper",
         "m6": "paper", "m7": "paper", "m8": "paper", "m9": "paper", "m10": "paper",
         "m11": "paper", "m5w": "paper's check", "m6w": "paper's check",
         "m7w": "paper's check", "m4b": "reading of the paper", "m7b": "reading of the paper",
         "m11b": "reading of the paper"}


def describe_method(name: str) -> str:
    """One line on method ``name``: what it plans with and where it comes from (the paper,
    the paper's own check, a reading of its text, or an extension of convnav's)."""
    check_method(name)
    return f"{DESCRIPTIONS[name]} [{KINDS.get(name, 'extension')}]"


def check_method(name: str) -> str:
    """``name`` if it is a known method, else InvalidParameterError listing them."""
    if name not in DESCRIPTIONS:
        raise InvalidParameterError(
            f"method: unknown {name!r}; known: "
            f"{', '.join([*METHODS, *EXTRA_METHODS, 'straight'])}")
    return name


def plan_method(name: str, hill: Hill, start: ArrayLike, goal: ArrayLike, *, seed: int = 0,
                topt: Any = None, goal_half_width: float | None = None) -> MethodOutcome:
    """Plan from start to goal with method ``name``. ``seed`` drives the RRT planners;
    ``topt`` may pass a :class:`convnav.topt.Topt` to reuse its compiled problems;
    ``goal_half_width`` (plan units) defaults to the hill's (``convnav.scale``)."""
    check_method(name)
    eta = goal_half_width
    if name == "straight":
        from convnav.planners.shortest import straight_line_plan

        t0 = time.perf_counter()
        plan = straight_line_plan(hill, start, goal, goal_half_width=eta)
        return MethodOutcome(name, True, plan, "written", time.perf_counter() - t0)
    if name == "m3s":
        return _smoothed_rrt(hill, start, goal, seed, topt, eta)
    if name in TOPT_PRESETS:
        from convnav.topt import Topt

        solver = topt if topt is not None else Topt(hill)
        res, fallback = solve_topt(solver, start, goal, TOPT_PRESETS[name], seed=seed,
                                   method=name, goal_half_width=eta)
        stats = {"iterations": res.iterations, "objective": res.objective,
                 "max_violation": res.max_violation, "solver_status": res.solver_status,
                 **fallback}
        if res.certificate is not None:
            stats["certificate"] = res.certificate.to_json()
        out = MethodOutcome(name, res.feasible, res.plan if res.feasible else None,
                            res.status.value, res.solve_time_s + fallback.get(
                                "rrt_time_s", 0.0), stats)
        preset = TOPT_PRESETS[name]
        if out.plan is not None and preset.mode.value == "dm" and not preset.path_wise:
            return _with_proof(out, hill, required=False)  # the waypoint rule: proof attached
        return out
    from convnav.planners.search import plan_rrt

    options = RRT_PRESETS[name]
    rrt = plan_rrt(hill, start, goal, options, seed=seed, method=name, goal_half_width=eta)
    out = MethodOutcome(name, rrt.found, rrt.plan if rrt.found else None,
                        "found" if rrt.found else rrt.reason, rrt.solve_time_s,
                        {"iterations": rrt.iterations, "tree_size": rrt.tree_size})
    if out.plan is None or options.constraint is not Constraint.DM:
        return out
    return _with_proof(out, hill, required=options.path_wise)


def _with_proof(out: MethodOutcome, hill: Hill, *, required: bool) -> MethodOutcome:
    """A D_m < 0 plan with the proof that D_m < 0 along its whole path in its meta
    (``convnav.pathcheck``); under the path-wise rule (``required``) a plan without one is
    a failure that says why. The proof's time counts as planning time."""
    from dataclasses import replace

    from convnav.pathcheck import proof_meta
    from convnav.simulate import simulate

    assert out.plan is not None
    t0 = time.perf_counter()
    sim = simulate(out.plan, hill, particles=3)
    plan = replace(out.plan, meta={**out.plan.meta, "path_contraction": proof_meta(sim)})
    spent = out.time_s + time.perf_counter() - t0
    if sim.path_contracting or not required:
        return replace(out, plan=plan, time_s=spent)
    return MethodOutcome(out.method, False, None, f"found a plan, but D_m < 0 along it is "
                         f"{sim.path_contraction.replace('_', ' ')} (convnav.pathcheck)",
                         spent, {**out.stats, "path_max_D_m": sim.path_max_D_m})


def solve_topt(solver: Any, start: ArrayLike, goal: ArrayLike, options: Any, *,
               seed: int = 0, method: str | None = None, **kwargs: Any) -> tuple[Any, dict]:
    """T-OPT with these options. With no initial guess given, a failed solve that no
    certificate ended is retried once from an RRT plan of the same ``seed``:

    * under the path-wise D_m rule, from a CR-RRT plan (m6's search with the same power
      bounds, D_m < 0 along every action): a guess inside the start's cell that meets the
      contracting headings;
    * on ground that can be flat (grids, DEMs), from a B-RRT plan (m3's search): a path
      that keeps off flat and too-steep ground action by action, where the traversable
      lattice path (``convnav.cellpath``) led IPOPT nowhere. Measured on the Jacksboro
      crop's 48 experiment pairs, m1 converged on 31 from the lattice path; see
      docs/hills.md for what the retry adds.

    Returns the result and what the fallback did ({} when it did not run; its search time
    is ``rrt_time_s``, counted in the method's time). The search and the retry run within
    what the first solve left of the time limit (``convnav.topt.deadline``): with under
    REFINE_MIN_TIME left there is no retry, and ``fallback_skipped`` says so."""
    from dataclasses import replace

    from convnav.flat import planning_slope
    from convnav.planners.search import plan_rrt
    from convnav.topt.deadline import Deadline, capped_limit
    from convnav.topt.result import with_effort
    from convnav.topt.rough import REFINE_MIN_TIME

    deadline = Deadline(options.time_limit)
    init = kwargs.pop("init", None)  # the retry passes its own
    res = solver.solve(start, goal, options, method=method, init=init, **kwargs)
    if res.feasible or res.certificate is not None or init is not None:
        return res, {}
    if options.path_wise:
        name, rrt_opts = "cr-rrt", replace(RRT_PRESETS["m6"], p_min=options.p_min,
                                           p_max=options.p_max, p_fixed=options.p_fixed)
        rrt_method = "m6"
    elif planning_slope(solver.hill):
        name, rrt_opts, rrt_method = "b-rrt", RRT_PRESETS["m3"], "m3"
    else:
        return res, {}
    left = deadline.left()
    if left < REFINE_MIN_TIME:
        return res, {"fallback": name, "first_status": res.status.value,
                     "fallback_skipped": f"{max(left, 0.0):.1f} s left of the "
                                         f"{options.time_limit:g} s limit"}
    rrt = plan_rrt(solver.hill, start, goal,
                   replace(rrt_opts, time_limit=min(rrt_opts.time_limit, left)), seed=seed,
                   method=rrt_method, goal_half_width=kwargs.get("goal_half_width"))
    info: dict[str, Any] = {"fallback": name, "rrt_time_s": rrt.solve_time_s,
                            "rrt_found": rrt.found, "first_status": res.status.value}
    guess = rrt.plan if rrt.plan is not None else rrt.rejected_plan
    left = deadline.left()
    if guess is None or left < REFINE_MIN_TIME:
        if guess is not None:
            info["fallback_skipped"] = f"{max(left, 0.0):.1f} s left after the search"
        return res, info
    # in whole steps, like every limit that a solver object is cached by
    limit = capped_limit(options.time_limit, left) or options.time_limit
    try:
        second = solver.solve(start, goal, replace(options, time_limit=limit), method=method,
                              init=guess, **kwargs)
    except SimulationError as exc:
        # the guess replays its plan in map units; a path the search's own check passed
        # can still stop there at the flat threshold (seen once on the 180 m crop)
        info["fallback_skipped"] = f"its plan could not be replayed as a guess: {exc}"
        return res, info
    return with_effort(second, [res]), info


def _smoothed_rrt(hill: Hill, start: ArrayLike, goal: ArrayLike, seed: int,
                  topt: Any, eta: float | None) -> MethodOutcome:
    """m3s: B-RRT (m3, this seed), then T-OPT with the paper's cost (m2) from its plan. The
    time is both planners' together."""
    from convnav.planners.search import plan_rrt
    from convnav.topt import Topt

    rrt = plan_rrt(hill, start, goal, RRT_PRESETS["m3"], seed=seed, method="m3",
                   goal_half_width=eta)
    guess = rrt.plan if rrt.plan is not None else rrt.rejected_plan
    if guess is None:
        return MethodOutcome("m3s", False, None, f"B-RRT found no path: {rrt.reason}",
                             rrt.solve_time_s, {"iterations": rrt.iterations})
    solver = topt if topt is not None else Topt(hill)
    res = solver.solve(start, goal, TOPT_PRESETS["m2"], init=guess, method="m3s",
                       goal_half_width=eta)
    stats = {"rrt_time_s": rrt.solve_time_s, "rrt_tree_size": rrt.tree_size,
             "iterations": res.iterations, "objective": res.objective,
             "max_violation": res.max_violation, "solver_status": res.solver_status}
    return MethodOutcome("m3s", res.feasible, res.plan if res.feasible else None,
                         res.status.value, rrt.solve_time_s + res.solve_time_s, stats)
