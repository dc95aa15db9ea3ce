"""``make demo``: plan on the paper hill and compare the kinematic convergence figures.

From a fixed start to a fixed goal it plans the straight-line baseline (p = 1), T-OPT
method 2 (unconstrained, p in [0, 2]), T-OPT method 8 (D_a < 0) and B-RRT (method 3),
simulates each with 40 particles, prints a table, and writes the plans to logs/.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from convnav.hill import PaperHill
from convnav.metrics import acceleration_cost
from convnav.plan import Plan, write_plan
from convnav.planners.presets import rrt_preset
from convnav.planners.search import plan_rrt
from convnav.planners.shortest import straight_line_plan
from convnav.simulate import simulate
from convnav.topt import Topt
from convnav.topt.presets import topt_preset

START = (-1.5, 0.3)
GOAL = (1.2, 2.0)


def main(out_dir: str = "logs") -> int:
    hill = PaperHill()
    topt = Topt(hill)
    plans: list[tuple[str, Plan | None, float]] = [
        ("straight", straight_line_plan(hill, START, GOAL), 0.0)]
    for name in ("m2", "m8"):
        solved = topt.solve(START, GOAL, topt_preset(name), method=name)
        plans.append((f"T-OPT {name}", solved.plan if solved.feasible else None,
                      solved.solve_time_s))
    rrt = plan_rrt(hill, START, GOAL, rrt_preset("m3"), seed=0, method="m3")
    plans.append(("B-RRT m3", rrt.plan, rrt.solve_time_s))
    print(f"convnav demo: paper hill, start {list(START)}, goal {list(GOAL)}, 40 particles")
    print(f"{'method':<10} {'log E_a':>8} {'log E_m':>8} {'lin log E_a':>11} {'J_accel':>9} "
          f"{'length':>7} {'goal':>5} {'plan s':>7}")
    for label, plan, seconds in plans:
        if plan is None:
            print(f"{label:<10} no feasible plan")
            continue
        res = simulate(plan, hill)
        j = acceleration_cost(plan, res.boundaries, hill)
        lin = math.log(res.linearized.E_a) if res.linearized.E_a > 0 else -math.inf
        print(f"{label:<10} {res.log_E_a:>+8.3f} {res.log_E_m:>+8.3f} {lin:>+11.3f} "
              f"{j:>9.3g} {res.path_length:>7.3f} {res.goal_reached!s:>5} {seconds:>7.3f}")
        write_plan(plan, Path(out_dir) / f"demo_{label.split()[-1]}.json")
    print(f"plans written to {out_dir}/demo_*.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
