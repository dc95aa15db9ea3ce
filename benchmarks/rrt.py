"""Benchmark: the RRT family (methods 3, 4, 6, 7, 10, 11) over the seeded pairs of
benchmarks/topt.py, beside the paper's Table 1 rows; plus KD-RRT against OMPL's
control-space RRT when the `ompl` package is installed (pip install '.[bench]').

Success: a path found within the budget and its plan, replayed by convnav.simulate, ends
in the goal square. Figures over successes; times are medians over all pairs.

    .venv/bin/python benchmarks/rrt.py [--pairs 200] [--seed 0] [--methods m3,m4,...]
        [--star-extension biased] [--star-budget SECONDS ITERATIONS] [--no-rewire]
        [--no-scaling] [--codegen DIR]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from dataclasses import replace
from typing import Any, ClassVar

import numpy as np

from convnav.hill import PaperHill
from convnav.methods import paper_row
from convnav.metrics import acceleration_cost
from convnav.paper import TABLE1, mean_sd
from convnav.planners import search
from convnav.planners.compiled import KERNEL_CODES, CompiledKernels, kernels_for
from convnav.planners.presets import rrt_preset
from convnav.planners.rrt import Constraint, StarExtension
from convnav.planners.search import plan_rrt
from convnav.planners.tree import Tree
from convnav.simulate import simulate
from convnav.trials import random_pairs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--methods", default="m3,m10,m6,m4,m11,m7")
    ap.add_argument("--ompl-pairs", type=int, default=20)
    ap.add_argument("--codegen", default=None, metavar="DIR",
                    help="the kernels compiled to C, cached in DIR (default: "
                         "$CONVNAV_RRT_CODEGEN, else interpreted)")
    ap.add_argument("--star-extension", choices=[e.value for e in StarExtension], default=None,
                    help="RRT* methods extend this way instead of their preset's")
    ap.add_argument("--star-budget", type=float, nargs=2, metavar=("SECONDS", "ITERATIONS"),
                    default=None, help="RRT* methods get this time and iteration budget")
    ap.add_argument("--rewire", action=argparse.BooleanOptionalAction, default=None,
                    help="RRT* methods rewire their neighbours (or not) instead of as preset")
    ap.add_argument("--scaling", action=argparse.BooleanOptionalAction, default=True,
                    help="microseconds per iteration at 10k, 100k and 400k nodes")
    args = ap.parse_args()
    hill = PaperHill()
    kernels, build = kernels_for(hill, 16, codegen=args.codegen)
    build += kernels_for(hill, 8, codegen=args.codegen)[1]  # KD-RRT's, for the OMPL run
    print(f"kernels: {'C, cached in ' + str(kernels.codegen) if kernels.codegen else 'interpreted'}"
          f", built in {build:.1f} s (outside every timed search)")
    pairs = random_pairs(hill, args.pairs, args.seed)
    print(f"RRT benchmark: {args.pairs} pairs (seed {args.seed}); search seed = pair index")
    print(f"{'method':<6} {'S %':>6} {'paper':>6} {'log E_a':>16} {'paper':>7} "
          f"{'log E_m':>16} {'paper':>8} {'J_accel':>9} {'length':>7} {'med t s':>8} "
          f"{'paper s':>8} {'speed-up':>9} {'E_m<1':>8}")
    for name in args.methods.split(","):
        opts = rrt_preset(name)
        if opts.star and args.star_extension is not None:
            opts = replace(opts, star_extension=StarExtension(args.star_extension))
        if opts.star and args.rewire is not None:
            opts = replace(opts, rewire=args.rewire)
        if opts.star and args.star_budget is not None:
            opts = replace(opts, time_limit=args.star_budget[0],
                           max_iter=int(args.star_budget[1]))
        ok, lea, lem, jac, lengths, times, em_below = 0, [], [], [], [], [], 0
        iterations: list[int] = []
        for i, (start, goal) in enumerate(pairs):
            res = plan_rrt(hill, start, goal, opts, seed=i, kernels=kernels, method=name)
            times.append(res.solve_time_s)
            iterations.append(res.iterations)
            if res.plan is None:
                continue
            sim = simulate(res.plan, hill)
            if not sim.goal_reached:
                continue
            ok += 1
            lea.append(sim.log_E_a)
            lem.append(sim.log_E_m)
            jac.append(acceleration_cost(res.plan, sim.boundaries, hill))
            lengths.append(sim.path_length)
            em_below += sim.E_m < 1.0
        row = TABLE1[paper_row(name)]
        med = statistics.median(times)
        print(f"{name:<6} {100 * ok / len(pairs):>6.1f} {row.success:>6.1f} {mean_sd(lea):>16} "
              f"{row.log_ea[0]:>+7.2f} {mean_sd(lem):>16} {row.log_em[0]:>+8.4f} "
              f"{(np.mean(jac) if jac else float('nan')):>9.3g} "
              f"{(np.mean(lengths) if lengths else float('nan')):>7.3f} {med:>8.3f} "
              f"{row.time_s[0]:>8.3g} {row.time_s[0] / med:>8.0f}x {em_below:>4}/{ok:<3}")
        print(f"       {opts.star_extension.value + ' extension, ' if opts.star else ''}"
              f"{('' if opts.rewire else 'no ') + 'rewiring, ' if opts.star else ''}"
              f"budget {opts.time_limit:g} s / {opts.max_iter} iterations; median iterations "
              f"{statistics.median(iterations):.0f}, "
              f"{1e6 * sum(times) / max(sum(iterations), 1):.0f} us per iteration")
    if args.scaling:
        tree_scaling(hill, kernels)
    try:
        import ompl  # noqa: F401
    except ImportError:
        print("\nKD-RRT against OMPL: skipped (the `ompl` package is not installed; "
              "pip install '.[bench]')")
        return
    compare_with_ompl(hill, kernels, random_pairs(hill, args.ompl_pairs, args.seed))


class _Grown(Exception):
    """The clocked tree reached the size the scaling run needs."""


class _ClockedTree(Tree):
    """The search's tree, with the clock read as it passes the sizes in ``marks``."""

    marks: ClassVar[dict[int, list[float]]] = {}
    stop = 0

    def add(self, *args: Any) -> int:
        i = super().add(*args)
        for n, t in self.marks.items():
            if self.size in (n, n + SCALING_WINDOW):
                t.append(time.perf_counter())
        if self.size >= self.stop:
            raise _Grown
        return i


SCALING_SIZES = (10_000, 100_000, 400_000)
SCALING_WINDOW = 2000


def tree_scaling(hill: PaperHill, kernels: CompiledKernels) -> None:
    """Cost per iteration as the tree grows: the tree's own queries (nearest, within r,
    add) on random nodes, and whole B-RRT / B-RRT* iterations of a search whose goal is
    never reached (a goal square of half width 1e-9), timed over SCALING_WINDOW
    iterations after the tree has grown to each size."""
    rng = np.random.default_rng(0)
    dom = hill.domain
    print(f"\nCost per iteration against tree size (mean over {SCALING_WINDOW} iterations "
          "at each size):")
    tree = Tree(np.zeros(2))
    cells = []
    for n in SCALING_SIZES:
        while tree.size < n:
            tree.add(dom.sample(rng, 1)[0], int(rng.integers(tree.size)), 0.0, 1.0, 0.0, 1.0,
                     0.0, 0.0)
        queries = dom.sample(rng, SCALING_WINDOW)
        # a search queries every iteration, so its index never lags by more than one
        # rebuild; this tree grew without queries, so it is indexed before the clock starts
        tree.nearest(queries[0])
        t = time.perf_counter()
        for q in queries:
            tree.nearest(q)
            tree.within(q, 0.025)
            tree.add(q, 0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0)
        cells.append(f"{n // 1000}k: {1e6 * (time.perf_counter() - t) / SCALING_WINDOW:.1f}")
    print("  tree queries (nearest + within r + add), us: " + ", ".join(cells))
    start, goal = (-1.5, 0.3), (1.9, 2.4)
    for name, sizes in (("m3", SCALING_SIZES), ("m4", SCALING_SIZES[:2])):
        clock = _ClockedTree.marks = {n: [] for n in sizes}
        last = sizes[-1] + SCALING_WINDOW
        # seconds per added node between n and n + SCALING_WINDOW nodes of one search
        base = replace(rrt_preset(name), time_limit=3600.0, max_iter=10 * last)
        _ClockedTree.stop = last
        vars(search)["Tree"] = _ClockedTree  # the search builds its tree from this name
        try:
            plan_rrt(hill, start, goal, base, seed=0, kernels=kernels, goal_half_width=1e-9)
            raise AssertionError("the search ended before the tree reached its size")
        except _Grown:
            pass
        finally:
            vars(search)["Tree"] = Tree
        cells = [f"{n // 1000}k: {1e6 * (t[1] - t[0]) / SCALING_WINDOW:.0f}"
                 for n, t in clock.items()]
        print(f"  {name} whole iterations per added node, us: " + ", ".join(cells))


def _ompl_solve(start: np.ndarray, goal: np.ndarray, seconds: float) -> tuple[bool, float]:
    """OMPL 2.0's control-space RRT on the same problem: state (x, y) on the map, control
    theta, unit-speed propagation by two RK4 steps over each 0.025 step, goal bias 0.05,
    goal reached within 0.05 of the goal centre (a circle inside convnav's square)."""
    from ompl import base as ob
    from ompl import control as oc

    def propagate(state_in, control, duration, state_out) -> None:  # type: ignore[no-untyped-def]
        x, y, th = state_in[0], state_in[1], control[0]
        h = duration / 2
        c, s = math.cos(th), math.sin(th)

        def f(px: float, py: float) -> tuple[float, float]:
            cu = math.cos(px * (1 + py))
            gx, gy = cu * (1 + py), 3 + cu * px
            n = math.hypot(gx, gy)
            return (c * gx - s * gy) / n, (s * gx + c * gy) / n

        for _ in range(2):
            k1 = f(x, y)
            k2 = f(x + 0.5 * h * k1[0], y + 0.5 * h * k1[1])
            k3 = f(x + 0.5 * h * k2[0], y + 0.5 * h * k2[1])
            k4 = f(x + h * k3[0], y + h * k3[1])
            x += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            y += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        state_out[0], state_out[1] = x, y

    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, -2.0)
    bounds.setHigh(0, 2.0)
    bounds.setLow(1, 0.0)
    bounds.setHigh(1, 2.5)
    space.setBounds(bounds)
    cspace = oc.RealVectorControlSpace(space, 1)
    cb = ob.RealVectorBounds(1)
    cb.setLow(-math.pi)
    cb.setHigh(math.pi)
    cspace.setBounds(cb)
    ss = oc.SimpleSetup(cspace)
    si = ss.getSpaceInformation()
    ss.setStateValidityChecker(lambda st: si.satisfiesBounds(st))
    ss.setStatePropagator(propagate)
    si.setPropagationStepSize(0.025)
    si.setMinMaxControlDuration(1, 1)
    planner = oc.RRT(si)
    planner.setGoalBias(0.05)
    ss.setPlanner(planner)
    a, b = space.allocState(), space.allocState()
    a[0], a[1] = float(start[0]), float(start[1])
    b[0], b[1] = float(goal[0]), float(goal[1])
    ss.setStartAndGoalStates(a, b, 0.05)
    t = time.perf_counter()
    solved = ss.solve(seconds)
    return bool(solved) and ss.haveExactSolutionPath(), time.perf_counter() - t


def compare_with_ompl(hill: PaperHill, kernels: CompiledKernels, pairs: np.ndarray) -> None:
    """KD-RRT with no bias, p = 1, unit-speed actions of 0.025, 8 candidate actions per
    extension and the same goal bias as OMPL's RRT (0.05), against OMPL on the same pairs,
    in the same process. The kernels for 8 candidates are built before timing."""
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)
    kernels.candidates(pairs[0, 0], np.zeros(8), np.ones(8), 0.025, pairs[0, 1], 0.0,
                       (-2.0, 2.0, 0.0, 2.5), KERNEL_CODES[Constraint.NONE])
    opts = replace(rrt_preset("m3"), bias=0.0, p_fixed=1.0, goal_sample_rate=0.05, candidates=8)
    ours, theirs, brrt, found_ours, found_theirs, found_brrt = [], [], [], 0, 0, 0
    it_ours, it_brrt = [], []
    for i, (start, goal) in enumerate(pairs):
        res = plan_rrt(hill, start, goal, opts, seed=i, kernels=kernels)
        ours.append(res.solve_time_s)
        it_ours.append(res.iterations)
        found_ours += res.found
        ok, seconds = _ompl_solve(start, goal, 30.0)
        theirs.append(seconds)
        found_theirs += ok
        res = plan_rrt(hill, start, goal, rrt_preset("m3"), seed=i, kernels=kernels)
        brrt.append(res.solve_time_s)
        it_brrt.append(res.iterations)
        found_brrt += res.found
    mo, mt, mb = (statistics.median(x) for x in (ours, theirs, brrt))
    print(f"\nKD-RRT against OMPL 2.0 control::RRT ({len(pairs)} pairs, goal bias 0.05 both):")
    print(f"  convnav KD-RRT  median {mo:.4f} s, found {found_ours}/{len(pairs)}")
    print(f"  OMPL RRT        median {mt:.4f} s, found {found_theirs}/{len(pairs)}")
    print(f"  ratio OMPL / convnav: {mt / mo:.2f}x (target >= 1)")
    print(f"  B-RRT (m3, the preset) median {mb:.4f} s, found {found_brrt}/{len(pairs)}; "
          f"m3 / OMPL RRT: {mb / mt:.1f}x (target <= 20)")
    # How much of that ratio is the number of iterations the bias asks for
    io, ib = statistics.median(it_ours), statistics.median(it_brrt)
    uo, ub = (1e6 * sum(t) / max(sum(n), 1) for t, n in ((ours, it_ours), (brrt, it_brrt)))
    print(f"  median iterations: KD-RRT {io:.0f}, B-RRT {ib:.0f} ({ib / io:.1f}x); us per "
          f"iteration: KD-RRT {uo:.0f}, B-RRT {ub:.0f}; B-RRT at KD-RRT's cost per "
          f"iteration: {mb * uo / ub / mt:.1f}x OMPL")


if __name__ == "__main__":
    main()
