"""``make demo``: plan on the paper hill and report the kinematic convergence figures.

Runs the shortest-path baseline (straight line to the goal centre, p = 1) from a fixed
start to a fixed goal, writes the plan to logs/demo_shortest.json, and prints E_a, E_m,
J_accel, the linearized prediction and whether the goal is reached.
"""

from __future__ import annotations

import sys
from pathlib import Path

from convnav.hill import PaperHill
from convnav.metrics import acceleration_cost
from convnav.plan import write_plan
from convnav.planners.shortest import straight_line_plan
from convnav.simulate import simulate

START = (-1.5, 0.3)
GOAL = (1.2, 2.0)


def main(out_dir: str = "logs") -> int:
    hill = PaperHill()
    plan = straight_line_plan(hill, START, GOAL)
    path = write_plan(plan, Path(out_dir) / "demo_shortest.json")
    res = simulate(plan, hill)
    j = acceleration_cost(plan, res.boundaries, hill)
    print(f"convnav demo: paper hill, start {list(START)}, goal {list(GOAL)}")
    print(f"{'method':<10} {'log E_a':>9} {'log E_m':>9} {'lin log E_a':>12} {'J_accel':>9} "
          f"{'length':>7} {'goal':>5}")
    import math

    print(f"{plan.method:<10} {res.log_E_a:>+9.3f} {res.log_E_m:>+9.3f} "
          f"{math.log(res.linearized.E_a):>+12.3f} {j:>9.3g} {res.path_length:>7.3f} "
          f"{res.goal_reached!s:>5}")
    print(f"plan written to {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
