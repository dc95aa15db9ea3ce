"""The search loop of the RRT family (see ``convnav.planners.rrt`` for the algorithm)."""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.errors import InvalidParameterError
from convnav.hill import Domain, Hill
from convnav.plan import Plan, Segments
from convnav.planners.compiled import CompiledKernels
from convnav.planners.rrt import (
    STAR_POWERS,
    Constraint,
    RrtOptions,
    RrtResult,
    _allowed,
)
from convnav.planners.shortest import check_endpoints
from convnav.planners.tree import Tree


def _rng(seed: int | np.random.Generator | None) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None or isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise InvalidParameterError(
            f"`seed` must be an integer or a numpy Generator, got {seed!r}")
    return np.random.default_rng(int(seed))


class _Draws:
    """The random numbers of the search, drawn from the Generator in blocks (one call per
    block instead of four per iteration): a uniform u for goal sampling, the sample point,
    and the candidates' headings and powers."""

    BLOCK = 256

    def __init__(self, rng: np.random.Generator, dom: Domain, c: int, lo: float,
                 hi: float) -> None:
        self.rng, self.dom, self.c, self.lo, self.hi = rng, dom, c, lo, hi
        self.k = self.BLOCK

    def _refill(self) -> None:
        n, c, d = self.BLOCK, self.c, self.dom
        self.u = self.rng.random(n)
        self.samples = np.stack([self.rng.uniform(d.x_min, d.x_max, n),
                                 self.rng.uniform(d.y_min, d.y_max, n)], -1)
        self.theta = self.rng.uniform(-np.pi, np.pi, (n, c))
        self.powers = (self.rng.uniform(self.lo, self.hi, (n, c)) if self.hi > self.lo
                       else np.full((n, c), self.lo))
        self.k = 0

    def next(self) -> tuple[float, NDArray[np.float64], NDArray[np.float64],
                            NDArray[np.float64]]:
        if self.k == self.BLOCK:
            self._refill()
        k = self.k
        self.k += 1
        return float(self.u[k]), self.samples[k], self.theta[k], self.powers[k]


def plan_rrt(
    hill: Hill, start: ArrayLike, goal: ArrayLike, options: RrtOptions | None = None, *,
    seed: int | np.random.Generator = 0, method: str | None = None, keep_tree: bool = False,
    kernels: CompiledKernels | None = None,
) -> RrtResult:
    """Grow a tree from ``start`` until a node lies in the goal square (RRT), or k more
    iterations after that (RRT*), within the iteration and time budgets. ``kernels`` are
    the compiled inner-loop functions for this hill; pass them to reuse across searches."""
    o = options or RrtOptions()
    kern = kernels or CompiledKernels(hill)
    rng = _rng(seed)
    q0, q1 = check_endpoints(hill, start, goal)
    dom = hill.domain
    lo, hi = o.p_bounds
    eta = o.goal_half_width
    tree = Tree(q0)
    star_powers = np.array([p for p in STAR_POWERS if lo <= p <= hi] or [lo])
    t0 = time.perf_counter()
    draws = _Draws(rng, dom, o.candidates, lo, hi)
    box = (dom.x_min, dom.x_max, dom.y_min, dom.y_max)
    mode_code = {Constraint.NONE: 0, Constraint.DM: 1, Constraint.DA: 2}[o.constraint]
    goal_nodes: list[int] = []
    history: list[tuple[int, float]] = []
    first: int | None = None
    reason = "iteration budget exhausted"
    it = 0
    for it in range(1, o.max_iter + 1):
        if time.perf_counter() - t0 > o.time_limit:
            reason = "time budget exhausted"
            it -= 1
            break
        u, sample, theta, powers = draws.next()
        if u < o.goal_sample_rate:
            sample = q1
        i = tree.nearest(sample)
        qi = tree.pos[i]
        # RRT* extends like KD-RRT (nearest end wins); its bias acts in the rewiring.
        ends, integral, da, _, score = kern.candidates(qi, theta, powers, o.action_size, sample,
                                                       0.0 if o.star else o.bias, box,
                                                       mode_code)
        b = int(score.argmin())
        if not math.isfinite(score[b]):
            continue
        new = ends[b]
        edge = (float(theta[b]), float(powers[b]), float(integral[b]), o.action_size,
                tree.cost[i] + o.action_size * math.exp(o.bias * da[b]))
        parent = i
        if o.star:
            parent, edge = _best_parent(hill, kern, tree, o, i, new, edge, star_powers)
        th, p, integ, length, cost = edge
        duration = length * o.seconds_per_unit
        k = tree.add(new, parent, th, p, integ / duration, duration, length, cost)
        if o.star:
            _rewire(kern, tree, o, k, star_powers)
        if abs(new[0] - q1[0]) <= eta and abs(new[1] - q1[1]) <= eta:
            goal_nodes.append(k)
            if first is None:
                first = it
            if not o.star:
                reason = "goal reached"
                break
        if first is not None:
            history.append((it, float(np.min(tree.cost[goal_nodes]))))
            if o.star and it >= first + o.extra_iterations:
                reason = f"goal reached; {o.extra_iterations} more iterations of rewiring done"
                break
    elapsed = time.perf_counter() - t0
    found = bool(goal_nodes)
    best = min(goal_nodes, key=lambda j: tree.cost[j]) if found else -1
    plan = _plan_from_tree(hill, tree, best, q0, q1, o, method, elapsed, it) if found else None
    if found and reason.endswith("exhausted"):
        reason = f"goal reached; stopped early: {reason}"
    return RrtResult(
        found=found, plan=plan, reason=reason,
        iterations=it, tree_size=tree.size, solve_time_s=elapsed,
        best_cost=float(tree.cost[best]) if found else math.inf, goal_nodes=len(goal_nodes),
        first_found_iteration=first, cost_history=history, tree=tree if keep_tree else None,
    )


def _best_parent(
    hill: Hill, kern: CompiledKernels, tree: Tree, o: RrtOptions, nearest: int,
    new: NDArray[np.float64],
    edge: tuple[float, float, float, float, float], star_powers: NDArray[np.float64],
) -> tuple[int, tuple[float, float, float, float, float]]:
    """RRT*'s choice of parent for the candidate: the cheapest exact branch from a node
    within r."""
    near = tree.within(new, o.rewire_radius)
    near = near[near != nearest]
    if near.size > o.rewire_neighbors:
        d = np.sum((tree.pos[near] - new) ** 2, axis=1)
        near = near[np.argpartition(d, o.rewire_neighbors)[: o.rewire_neighbors]]
    if near.size == 0:
        return nearest, edge
    th, length, residual = kern.steer(tree.pos[near], new)
    ok = residual < 1e-9
    near, th, length = near[ok], th[ok], length[ok]
    if near.size == 0:
        return nearest, edge
    pw3 = np.resize(star_powers, 3)
    da, dm, integral = kern.branches(tree.pos[near], th, length, pw3)
    cost = length[:, None] * np.exp(o.bias * da)
    cost[~_allowed(o.constraint, da, dm)] = np.inf
    pick = np.argmin(cost, axis=1)
    nb = near.size
    total = tree.cost[near] + cost[np.arange(nb), pick]
    j = int(np.argmin(total))
    if not math.isfinite(total[j]) or total[j] >= edge[4]:
        return nearest, edge
    k = int(pick[j])
    return int(near[j]), (float(th[j]), float(pw3[k]), float(integral[j, k]),
                          float(length[j]), float(total[j]))


def _rewire(kern: CompiledKernels, tree: Tree, o: RrtOptions, k: int,
            star_powers: NDArray[np.float64]) -> None:
    """RRT*'s second half: near nodes that are cheaper to reach through the new node k
    take an exact branch from it (same branch cost and constraint as above)."""
    new = tree.pos[k]
    near = tree.within(new, o.rewire_radius)
    near = near[(near != k) & (near != tree.parent[k])]
    if near.size > o.rewire_neighbors:
        d = np.sum((tree.pos[near] - new) ** 2, axis=1)
        near = near[np.argpartition(d, o.rewire_neighbors)[: o.rewire_neighbors]]
    if near.size == 0:
        return
    th, length, residual = kern.steer(np.broadcast_to(new, (near.size, 2)).copy(),
                                      tree.pos[near])
    ok = residual < 1e-9
    near, th, length = near[ok], th[ok], length[ok]
    if near.size == 0:
        return
    pw3 = np.resize(star_powers, 3)
    da, dm, integral = kern.branches(np.broadcast_to(new, (near.size, 2)).copy(), th, length,
                                     pw3)
    cost = length[:, None] * np.exp(o.bias * da)
    cost[~_allowed(o.constraint, da, dm)] = np.inf
    pick = np.argmin(cost, axis=1)
    through = tree.cost[k] + cost[np.arange(near.size), pick]
    for j in np.flatnonzero(through < tree.cost[near] - 1e-12):
        m, c = int(near[j]), int(pick[j])
        duration = float(length[j]) * o.seconds_per_unit
        tree.reparent(m, k, float(th[j]), float(pw3[c]), float(integral[j, c]) / duration,
                      duration, float(length[j]), float(through[j]))


def _plan_from_tree(
    hill: Hill, tree: Tree, node: int, q0: NDArray[np.float64], q1: NDArray[np.float64],
    o: RrtOptions, method: str | None, elapsed: float, iterations: int,
) -> Plan:
    path = tree.path_to(node)[1:]
    seg = Segments(theta=tree.theta[path], p=tree.p[path], alpha=tree.alpha[path],
                   duration=tree.duration[path])
    waypoints = np.vstack([q0, tree.pos[path]])
    name = ("cr-" if o.constraint is not Constraint.NONE else ("b-" if o.bias else "kd-"))
    name += "rrt-star" if o.star else "rrt"
    meta = {"planner": name, "bias": o.bias, "constraint": o.constraint.value,
            "action_size": o.action_size, "rewire_radius": o.rewire_radius,
            "candidates": o.candidates, "p_bounds": list(o.p_bounds), "star": o.star,
            "extra_iterations": o.extra_iterations, "seconds_per_unit": o.seconds_per_unit,
            "tree_size": tree.size, "iterations": iterations, "solve_time_s": elapsed,
            "cost": float(tree.cost[node])}
    return Plan(hill=hill.spec(), start=(float(q0[0]), float(q0[1])),
                goal=(float(q1[0]), float(q1[1])), segments=seg,
                goal_half_width=o.goal_half_width, waypoints=waypoints,
                method=method or name, meta=meta)
