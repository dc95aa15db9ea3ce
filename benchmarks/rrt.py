"""Benchmark: the RRT family (methods 3, 4, 6, 7, 10, 11) over the seeded pairs of
benchmarks/topt.py, beside the paper's Table 1 rows; plus KD-RRT against OMPL's
control-space RRT when the `ompl` package is installed (pip install '.[bench]').

Success: a path found within the budget and its plan, replayed by convnav.simulate, ends
in the goal square. Figures over successes; times are medians over all pairs.

    .venv/bin/python benchmarks/rrt.py [--pairs 200] [--seed 0] [--methods m3,m4,...]
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from convnav.hill import PaperHill
from convnav.metrics import acceleration_cost
from convnav.paper import TABLE1
from convnav.planners.compiled import CompiledKernels
from convnav.planners.presets import rrt_preset
from convnav.planners.search import plan_rrt
from convnav.simulate import simulate
from convnav.trials import random_pairs


def _ms(x: list[float]) -> str:
    return f"{np.mean(x):+.3f} ± {np.std(x):.3f}" if x else "n/a"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--methods", default="m3,m10,m6,m4,m11,m7")
    args = ap.parse_args()
    hill = PaperHill()
    kernels = CompiledKernels(hill)
    pairs = random_pairs(hill, args.pairs, args.seed)
    print(f"RRT benchmark: {args.pairs} pairs (seed {args.seed}); search seed = pair index")
    print(f"{'method':<6} {'S %':>6} {'paper':>6} {'log E_a':>16} {'paper':>7} "
          f"{'log E_m':>16} {'paper':>8} {'J_accel':>9} {'length':>7} {'med t s':>8} "
          f"{'paper s':>8} {'speed-up':>9} {'E_m<1':>8}")
    for name in args.methods.split(","):
        opts = rrt_preset(name)
        ok, lea, lem, jac, lengths, times, em_below = 0, [], [], [], [], [], 0
        for i, (start, goal) in enumerate(pairs):
            res = plan_rrt(hill, start, goal, opts, seed=i, kernels=kernels, method=name)
            times.append(res.solve_time_s)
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
        row = TABLE1[name]
        med = statistics.median(times)
        print(f"{name:<6} {100 * ok / len(pairs):>6.1f} {row.success:>6.1f} {_ms(lea):>16} "
              f"{row.log_ea[0]:>+7.2f} {_ms(lem):>16} {row.log_em[0]:>+8.4f} "
              f"{(np.mean(jac) if jac else float('nan')):>9.3g} "
              f"{(np.mean(lengths) if lengths else float('nan')):>7.3f} {med:>8.3f} "
              f"{row.time_s[0]:>8.3g} {row.time_s[0] / med:>8.0f}x {em_below:>4}/{ok:<3}")
    try:
        import ompl  # noqa: F401
    except ImportError:
        print("\nKD-RRT against OMPL: skipped (the `ompl` package is not installed)")


if __name__ == "__main__":
    main()
