"""The search loop of the RRT family (see ``convnav.planners.rrt`` for the algorithm)."""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.contraction import certify, curvature_cells
from convnav.flat import max_slope, planning_slope
from convnav.grid_hill import cell_side
from convnav.hill import Hill
from convnav.plan import DEFAULT_GOAL_HALF_WIDTH, Plan, Segments
from convnav.planners.bias import bias_scale
from convnav.planners.compiled import CompiledKernels, kernel_code, kernels_for
from convnav.planners.draws import Draws, as_rng
from convnav.planners.executed import executed_check
from convnav.planners.rrt import (
    STAR_POWERS,
    Constraint,
    RrtOptions,
    RrtResult,
    StarExtension,
    constraint_allows,
)
from convnav.planners.tree import Tree
from convnav.planning import PlanningProblem
from convnav.scale import default_goal_half_width, scale_plan, working_hill


class Edge(NamedTuple):
    """The edge a new node is added with: heading theta, power p, I = int |g|^(p-1) ds
    along it, its arc length [plan units] and the branch cost from the start."""

    theta: float
    p: float
    integral: float
    length: float
    cost: float


def plan_rrt(
    hill: Hill, start: ArrayLike, goal: ArrayLike, options: RrtOptions | None = None, *,
    seed: int | np.random.Generator = 0, method: str | None = None, keep_tree: bool = False,
    kernels: CompiledKernels | None = None, goal_half_width: float | None = None,
) -> RrtResult:
    """Grow a tree from ``start`` until a node lies in the goal square of half width
    ``goal_half_width`` (plan units; default ``default_goal_half_width``) around ``goal``
    (RRT), or k more iterations after that (RRT*), within the iteration and time budgets.
    ``kernels`` are the compiled inner-loop functions for this hill; by default they come
    from the process's cache (``kernels_for``), built outside the timed region and reported
    as ``build_time_s``. On a map that is not the paper's size the search runs in map units
    (``convnav.scale``): the options' lengths (action size, rewire radius) are map units."""
    eta = default_goal_half_width(hill) if goal_half_width is None else goal_half_width
    PlanningProblem(hill, start, goal, eta)  # checked in the user's units
    options = options or RrtOptions()
    rng = as_rng(seed)
    res, grown = _search_once(hill, start, goal, options, rng, method, keep_tree, kernels, eta,
                              None)
    # A path whose executed robot fails is searched for again, with the same generator and
    # what is left of the budgets, until one passes or the budgets are spent: the tree
    # grows on without the segment the robot could not follow (``grown``), or, where that
    # segment is not known, a new tree is grown.
    restarts, rejected, why = 0, res.rejected_plan, res.reason
    while res.rejected_plan is not None:
        spent_s, spent_it = res.solve_time_s, res.iterations
        if options.time_limit - spent_s <= 0.0 or options.max_iter - spent_it < 1:
            break  # (checked before the options: a spent budget is not a valid one)
        left = replace(options, time_limit=options.time_limit - spent_s,
                       max_iter=options.max_iter - spent_it)
        restarts += 1
        res, grown = _search_once(hill, start, goal, left, rng, method, keep_tree, kernels,
                                  eta, grown)
        rejected = res.rejected_plan or rejected
        res = replace(res, solve_time_s=spent_s + res.solve_time_s,
                      iterations=spent_it + res.iterations)
    if rejected is None or res.found:
        return replace(res, restarts=restarts, rejected_plan=None)
    if res.rejected_plan is None:  # the last search found nothing: say why the path failed
        res = replace(res, reason=f"{res.reason} (after a rejected path: {why})")
    return replace(res, restarts=restarts, rejected_plan=rejected)


# An action is at most this many grid cells long: its flat and steep checks (midpoint and
# end) then fall at most half a cell apart. The presets' 0.025 map units are 0.4-0.5 of a
# cell on the crops convnav was measured on; on the whole Jacksboro DEM (25 x 35 km) they
# are 3.5 cells, and every B-RRT path found on 4 pairs crossed flat ground between checks.
# Half a cell (tried with ACTION_ERROR): 19 of 50 topobathy pairs (seed 1) at the budget.
MAX_ACTION_CELLS = 1.0
# On ground that can be flat, an action (or RRT* branch) whose two RK4 steps' error estimate
# (the embedded pair's or the step doubling's, the larger: ``compiled._action``) exceeds
# this fraction of its length is dropped, so the tree keeps actions the executed robot
# follows. On the topobathy DEM (2.4 km cells) a few actions of each found path missed their
# node by 30-900% of their length in an accurate integration, crossing flat ground between
# the checked midpoint and end; with the embedded pair alone, by up to 20%.
ACTION_ERROR = 0.01


def within_cells(hill: Hill, options: RrtOptions, scale: float) -> RrtOptions:
    """``options`` with the action size (map units; ``scale`` plan units each) cut to
    MAX_ACTION_CELLS of a grid hill's smaller cell side; unchanged on other hills."""
    side = cell_side(hill)
    if side is None:
        return options
    cap = MAX_ACTION_CELLS * side / scale
    return options if options.action_size <= cap else replace(options, action_size=cap)


def _search_once(hill: Hill, start: ArrayLike, goal: ArrayLike, options: RrtOptions,
                 rng: np.random.Generator, method: str | None, keep_tree: bool,
                 kernels: CompiledKernels | None, eta: float, tree: Tree | None
                 ) -> tuple[RrtResult, Tree | None]:
    """One search in map units (growing ``tree`` on, or a new tree where None), its result
    in the user's units (with ``keep_tree``, its ``tree`` in those), its path's execution
    checked; and where that rejects the path at a known segment, the tree without the node
    that segment reached and the nodes below it (``Tree.copy``), the tree a further search
    grows (the search's own tree is not changed after it is returned)."""
    work, s = working_hill(hill)
    options = within_cells(hill, options, s)
    res, best = _search(work, np.asarray(start, dtype=float) / s,
                        np.asarray(goal, dtype=float) / s, options, seed=rng, method=method,
                        kernels=kernels, goal_half_width=eta / s, tree=tree)
    grown, user = res.tree, None
    if keep_tree and grown is not None:
        user = grown
        if s != 1.0:
            user = grown.copy()
            user.pos[:] *= s
    res = replace(res, tree=user)
    if res.plan is not None and s != 1.0:
        res = replace(res, plan=scale_plan(res.plan, s, hill.spec(),
                                           {**res.plan.meta, "map_units": {"scale": s}}))
    res = executed_check(hill, res, options.time_limit, options.constraint is Constraint.NONE)
    if res.rejected_plan is None or res.failed_segment is None or grown is None:
        return res, None
    path = grown.path_to(best)  # the root, then the node each segment ends at
    return res, grown.copy(drop=int(path[min(res.failed_segment + 1, path.size - 1)]))


def _search(
    hill: Hill, start: ArrayLike, goal: ArrayLike, options: RrtOptions | None = None, *,
    seed: int | np.random.Generator = 0, method: str | None = None,
    kernels: CompiledKernels | None = None, goal_half_width: float = DEFAULT_GOAL_HALF_WIDTH,
    tree: Tree | None = None,
) -> tuple[RrtResult, int]:
    """``plan_rrt`` in the hill's own units, growing ``tree`` on (rooted at the start) or a
    new tree, and the goal node the path ends at (-1 where none)."""
    options = options or RrtOptions()
    problem = PlanningProblem(hill, start, goal, goal_half_width)
    rng = as_rng(seed)
    scale = bias_scale(hill) if options.bias else 1.0  # the paper's b on any terrain
    given, options = options.bias, replace(options, bias=options.bias * scale)
    build = 0.0
    if kernels is None:
        kern, build = kernels_for(hill, options.candidates)
    else:
        kern = kernels
    q0, q1 = problem.start, problem.goal
    dom = hill.domain
    lo, hi = options.p_bounds
    tree = Tree(q0) if tree is None else tree
    if options.path_wise:
        t0 = time.perf_counter()
        cells = curvature_cells(hill)  # cached per hill; its building is build time
        build += time.perf_counter() - t0
        t0 = time.perf_counter()
        cert = certify(hill, q0, q1, problem.goal_half_width, (lo, hi), cells)
        if cert is not None:
            return RrtResult(found=False, plan=None, reason=cert.status_text, iterations=0,
                             tree_size=tree.size, solve_time_s=time.perf_counter() - t0,
                             best_cost=math.inf, goal_nodes=0, first_found_iteration=None,
                             tree=tree, build_time_s=build, certificate=cert), -1
    code = kernel_code(options.constraint, options.path_wise)
    ceiling = max_slope(hill)
    # candidates and branches keep off flat ground and, on a DEM, off ground too steep,
    # and where the ground can be flat their RK4 steps keep within ACTION_ERROR
    slope = planning_slope(hill)
    floor = (slope, np.inf if ceiling is None else ceiling,
             ACTION_ERROR if slope > 0.0 else np.inf)
    # the 3 powers a branch kernel tries: {0, 1, 2} within the bounds, repeated to 3
    star_powers = np.resize([p for p in STAR_POWERS if lo <= p <= hi] or [lo], 3)
    # RRT* extends like KD-RRT (nearest end wins, its bias acts in the branch costs) unless
    # asked to extend with the biased selection (the paper's reading).
    extension_bias = (options.bias if not options.star
                      or options.star_extension is StarExtension.BIASED else 0.0)
    t0 = time.perf_counter()
    draws = Draws(rng, dom, options.candidates, lo, hi)
    box = (dom.x_min, dom.x_max, dom.y_min, dom.y_max)
    # a tree grown on may hold goal nodes already (RRT*: those off the rejected path); the
    # root is never one (a start in the goal square still gets a path)
    goal_nodes = [int(j) + 1 for j in np.flatnonzero(np.all(
        np.abs(tree.positions[1:] - q1) <= problem.goal_half_width, axis=1))]
    history: list[tuple[int, float]] = []
    first: int | None = 0 if goal_nodes else None
    reason = "iteration budget exhausted"
    it = 0
    for it in range(1, options.max_iter + 1):
        if time.perf_counter() - t0 > options.time_limit:
            reason = "time budget exhausted"
            it -= 1
            break
        u, sample, theta, powers = draws.next()
        if u < options.goal_sample_rate:
            sample = q1
        i = tree.nearest(sample)
        qi = tree.pos[i]
        ends, integral, da, _, score = kern.candidates(qi, theta, powers, options.action_size,
                                                       sample, extension_bias, box, code,
                                                       *floor)
        b = int(score.argmin())
        if not math.isfinite(score[b]):
            continue
        new = ends[b]
        edge = Edge(float(theta[b]), float(powers[b]), float(integral[b]), options.action_size,
                    tree.cost[i] + options.action_size * math.exp(options.bias * da[b]))
        parent = i
        if options.star:
            # the nodes within r of the new one, for the choice of parent and the rewiring
            around = tree.within(new, options.rewire_radius)
            parent, edge = _best_parent(kern, tree, options, i, new, edge, star_powers, around,
                                        floor)
        duration = edge.length * options.seconds_per_unit
        k = tree.add(new, parent, edge.theta, edge.p, edge.integral / duration, duration,
                     edge.length, edge.cost)
        if options.star and options.rewire:
            _rewire(kern, tree, options, k, star_powers, around, floor)
        if problem.in_goal(new):
            goal_nodes.append(k)
            if first is None:
                first = it
            if not options.star:
                reason = "goal reached"
                break
        if first is not None:
            history.append((it, float(np.min(tree.cost[goal_nodes]))))
            if options.star and it >= first + options.extra_iterations:
                reason = (f"goal reached; {options.extra_iterations} more iterations of "
                          f"{'rewiring' if options.rewire else 'choosing parents'} done")
                break
    elapsed = time.perf_counter() - t0
    found = bool(goal_nodes)
    best = min(goal_nodes, key=lambda j: tree.cost[j]) if found else -1
    plan = (_plan_from_tree(problem, tree, best, replace(options, bias=given), method, elapsed,
                            it, scale) if found else None)
    if found and reason.endswith("exhausted"):
        reason = f"goal reached; stopped early: {reason}"
    return RrtResult(
        found=found, plan=plan, reason=reason,
        iterations=it, tree_size=tree.size, solve_time_s=elapsed,
        best_cost=float(tree.cost[best]) if found else math.inf, goal_nodes=len(goal_nodes),
        first_found_iteration=first, cost_history=history, tree=tree, build_time_s=build,
    ), best


def _neighbours(tree: Tree, options: RrtOptions, q: NDArray[np.float64],
                near: NDArray[np.int_], *, skip: tuple[int, ...] = ()) -> NDArray[np.int_]:
    """Of ``near``, the nodes within r of q, those but ``skip``: the rewire_neighbors
    nearest when more."""
    for i in skip:
        near = near[near != i]
    if near.size > options.rewire_neighbors:
        d = np.sum((tree.pos[near] - q) ** 2, axis=1)
        near = near[np.argpartition(d, options.rewire_neighbors)[: options.rewire_neighbors]]
    return near


def _cheapest_branches(
    kern: CompiledKernels, options: RrtOptions, origins: NDArray[np.float64],
    th: NDArray[np.float64], length: NDArray[np.float64], branch_powers: NDArray[np.float64],
    floor: tuple[float, float, float],
) -> tuple[NDArray[np.float64], NDArray[np.int_], NDArray[np.float64]]:
    """Each exact branch's cost at its cheapest allowed power (inf where none is allowed),
    that power's column and I at every power: branch cost = length exp(b D_a)."""
    da, dm, dm_path, integral, slope2, steep2, err2 = kern.branches(origins, th, length,
                                                              branch_powers)
    cost = length[:, None] * np.exp(options.bias * da)
    cost[~constraint_allows(options.constraint, da,
                            dm_path if options.path_wise else dm)] = np.inf
    cost[slope2 < floor[0] ** 2] = np.inf  # the branch crosses flat ground
    cost[steep2 > floor[1] ** 2] = np.inf  # ... or steep ground
    cost[err2 > (floor[2] * length[:, None]) ** 2] = np.inf  # ... or is integrated badly
    pick = np.argmin(cost, axis=1)
    return cost[np.arange(pick.size), pick], pick, integral


def _best_parent(
    kern: CompiledKernels, tree: Tree, options: RrtOptions, nearest: int,
    new: NDArray[np.float64], edge: Edge, star_powers: NDArray[np.float64],
    around: NDArray[np.int_], floor: tuple[float, float, float],
) -> tuple[int, Edge]:
    """RRT*'s choice of parent for the candidate: the cheapest exact branch from a node
    within r, or the candidate's own edge when none is cheaper. With the biased extension
    the extension's nearest node competes too (its exact branch may take another p than
    the sampled candidate); with the nearest-end extension it does not."""
    near = _neighbours(tree, options, new, around, skip=(nearest,))
    # A branch costs more than nothing: a node already dearer than the candidate's edge
    # cannot win, so it is not steered to (the choice is the same, at less cost).
    near = near[tree.cost[near] < edge.cost]
    if near.size:
        th, length, residual = kern.steer(tree.pos[near], new)
        ok = residual < 1e-9
        near, th, length = near[ok], th[ok], length[ok]
    else:
        th = length = np.zeros(0)
    if options.star_extension is StarExtension.BIASED:
        # the paper's reading: the nearest node competes; its arc to the candidate is the
        # extension's own (the arc-length flow does not depend on p), so it needs no steering
        near = np.append(near, nearest)
        th, length = np.append(th, edge.theta), np.append(length, edge.length)
    if near.size == 0:
        return nearest, edge
    cost, pick, integral = _cheapest_branches(kern, options, tree.pos[near], th, length,
                                              star_powers, floor)
    total = tree.cost[near] + cost
    j = int(np.argmin(total))
    if not math.isfinite(total[j]) or total[j] >= edge.cost:
        return nearest, edge
    k = int(pick[j])
    return int(near[j]), Edge(float(th[j]), float(star_powers[k]), float(integral[j, k]),
                              float(length[j]), float(total[j]))


def _rewire(kern: CompiledKernels, tree: Tree, options: RrtOptions, k: int,
            star_powers: NDArray[np.float64], around: NDArray[np.int_],
            floor: tuple[float, float, float]) -> None:
    """RRT*'s second half: near nodes (``around``, those within r of the new node k before
    it was added) that are cheaper to reach through k take an exact branch from it (same
    branch cost and constraint as above)."""
    new = tree.pos[k]
    near = _neighbours(tree, options, new, around, skip=(int(tree.parent[k]),))
    # only a node dearer than k can get cheaper through k: the others are not steered to
    near = near[tree.cost[near] > tree.cost[k]]
    if near.size == 0:
        return
    th, length, residual = kern.steer(np.broadcast_to(new, (near.size, 2)).copy(),
                                      tree.pos[near])
    ok = residual < 1e-9
    near, th, length = near[ok], th[ok], length[ok]
    if near.size == 0:
        return
    cost, pick, integral = _cheapest_branches(
        kern, options, np.broadcast_to(new, (near.size, 2)).copy(), th, length, star_powers, floor)
    through = tree.cost[k] + cost
    for j in np.flatnonzero(through < tree.cost[near] - 1e-12):
        m, c = int(near[j]), int(pick[j])
        duration = float(length[j]) * options.seconds_per_unit
        tree.reparent(m, k, float(th[j]), float(star_powers[c]), float(integral[j, c]) / duration,
                      duration, float(length[j]), float(through[j]))


def _plan_from_tree(
    problem: PlanningProblem, tree: Tree, node: int, options: RrtOptions, method: str | None,
    elapsed: float, iterations: int, scale: float = 1.0,
) -> Plan:
    path = tree.path_to(node)[1:]
    seg = Segments(theta=tree.theta[path], p=tree.p[path], alpha=tree.alpha[path],
                   duration=tree.duration[path])
    waypoints = np.vstack([problem.start, tree.pos[path]])
    name = ("cr-" if options.constraint is not Constraint.NONE
            else ("b-" if options.bias else "kd-"))
    name += "rrt-star" if options.star else "rrt"
    meta = {"planner": name, "bias": options.bias, "bias_scale": scale,
            "constraint": options.constraint.value,
            "contraction": options.contraction.value,
            "action_size": options.action_size, "rewire_radius": options.rewire_radius,
            "candidates": options.candidates, "p_bounds": list(options.p_bounds),
            "star": options.star, "extra_iterations": options.extra_iterations,
            "star_extension": options.star_extension.value, "rewire": options.rewire,
            "seconds_per_unit": options.seconds_per_unit,
            "tree_size": tree.size, "iterations": iterations, "solve_time_s": elapsed,
            "cost": float(tree.cost[node])}
    return Plan(hill=problem.hill.spec(), start=problem.start_point, goal=problem.goal_point,
                segments=seg, goal_half_width=problem.goal_half_width, waypoints=waypoints,
                method=method or name, meta=meta)
