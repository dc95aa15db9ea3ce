"""Regenerate the fixed plans of tests/data (run from the repository root):

    .venv/bin/python -m tests.data.make_plans

The files are committed; the tests read them and never re-plan, so a planner change does
not silently change what the physics tests check. Each plan is on the paper hill.

| file | what it is |
|---|---|
| convergent_topt_m2.json | T-OPT method 2 (unconstrained, p in [0, 2]): strongly convergent |
| convergent_topt_m8.json | T-OPT method 8 (D_a < 0): p at its bounds 0 and 2 on long stretches |
| divergent_straight.json | the straight line at p = 1 across a side slope: divergent |
| jagged_rrt_m3.json | B-RRT method 3 (seed 3): many short, jagged actions |
| straight_p2.json | a straight line driven at p = 2 throughout: p far from 1 |
| saturated_topt_m8.json | T-OPT m8, calibration pair 6 (seed 11): log E_a -7.57, saturated |
| saturated_topt_m2.json | T-OPT m2, calibration pair 10 (seed 11): log E_a -8.39, saturated |

``python -m tests.data.make_plans NAME ...`` regenerates only the named files.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from convnav.discretization import Discretization
from convnav.hill import PaperHill
from convnav.methods import plan_method
from convnav.plan import Plan
from convnav.planfile import write_plan
from convnav.planners.shortest import straight_line_plan
from convnav.trials import random_pairs
from convnav.waypoints import segments_from_waypoints

HERE = Path(__file__).resolve().parent


def straight_p2(hill: PaperHill, start: tuple[float, float], goal: tuple[float, float]) -> Plan:
    grid = Discretization()
    q0, q1 = np.asarray(start), np.asarray(goal)
    s = np.linspace(0.0, 1.0, grid.n)[:, None]
    pos = q0 + s * (q1 - q0)
    vel = np.broadcast_to((q1 - q0) / grid.horizon, pos.shape)
    seg = segments_from_waypoints(hill, pos, vel, np.full(grid.n, 2.0), grid.dt)
    return Plan(hill=hill.spec(), start=start, goal=goal, segments=seg, waypoints=pos,
                method="straight-p2", meta={"planner": "tests/data/make_plans.py", "p": 2.0})


def main(names: list[str] | None = None) -> None:
    hill = PaperHill()
    calibration_pairs = random_pairs(hill, 60, 11)
    a, b = (-1.2, 0.6), (0.2, 1.4)
    plans = {
        "convergent_topt_m2": plan_method("m2", hill, a, b).plan,
        "convergent_topt_m8": plan_method("m8", hill, (0.6, 0.4), (-0.4, 1.6)).plan,
        "divergent_straight": straight_line_plan(hill, (-1.5, 0.3), (-0.5, 1.0)),
        "jagged_rrt_m3": plan_method("m3", hill, (-0.3, 2.2), (0.3, 2.0), seed=3).plan,
        "straight_p2": straight_p2(hill, (0.9, 0.5), (1.5, 1.3)),
        "saturated_topt_m8": plan_method("m8", hill, *calibration_pairs[6]).plan,
        "saturated_topt_m2": plan_method("m2", hill, *calibration_pairs[10]).plan,
    }
    for name, plan in plans.items():
        if names and name not in names:
            continue
        assert plan is not None, name
        write_plan(plan, HERE / f"{name}.json")


if __name__ == "__main__":
    main(sys.argv[1:])
