"""``make demo``: plan on the paper hill, then check the plans in physics.

From a fixed start to a fixed goal it plans the straight-line baseline (p = 1), T-OPT
method 2 (unconstrained, p in [0, 2]), T-OPT method 8 (D_a < 0) and B-RRT (method 3);
simulates each kinematically (40 particles) and the straight line and T-OPT m2 also in
MuJoCo physics (the nominal robot and 40 perturbed copies); prints the comparison table;
writes the plans to logs/demo_*.json, the rerun recordings logs/demo.rrd (T-OPT m2) and
logs/demo_straight.rrd, and T-OPT m2's static figure logs/demo.png (validation.figure).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from convnav.hill import PaperHill
from convnav.metrics import acceleration_cost
from convnav.plan import Plan
from convnav.planfile import write_plan
from convnav.planners.presets import rrt_preset
from convnav.planners.search import plan_rrt
from convnav.planners.shortest import straight_line_plan
from convnav.simulate import simulate
from convnav.topt import Topt
from convnav.topt.presets import topt_preset
from validation.compare import compare
from validation.figure import draw_comparison
from validation.record import record_comparison
from validation.swarm import DEFAULT_TIMESTEP_S, SwarmOptions, at_timestep

START = (-1.5, 0.3)
GOAL = (1.2, 2.0)
PHYSICS = {"straight": "demo_straight.rrd", "T-OPT m2": "demo.rrd"}


def _f(v: float) -> str:
    return f"{v:+8.3f}" if math.isfinite(v) else f"{v!s:>8}"


def main(out_dir: str = "logs", robots: int = 40, speed_mps: float = 0.15,
         timestep: float = DEFAULT_TIMESTEP_S) -> int:
    """Plan, simulate, check in physics with the nominal robot and ``robots`` copies (the
    fastest segment at ``speed_mps``, physics step ``timestep``), and record; returns the
    exit status."""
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
    out = Path(out_dir)
    for label, plan, seconds in plans:
        if plan is None:
            print(f"{label:<10} no feasible plan")
            continue
        res = simulate(plan, hill)
        j = acceleration_cost(plan, res.boundaries, hill)
        lin = res.linearized.log_E_a
        print(f"{label:<10} {_f(res.log_E_a)} {_f(res.log_E_m)} {lin:>+11.3f} "
              f"{j:>9.3g} {res.path_length:>7.3f} {res.goal_reached!s:>5} {seconds:>7.3f}")
        write_plan(plan, out / f"demo_{label.split()[-1]}.json")
    print(f"plans written to {out_dir}/demo_*.json")

    print(f"\nphysics (MuJoCo, {robots + 1} robots) against kinematic:")
    print(f"{'method':<10} {'kin log E_a':>11} {'phys log E_a':>12} {'kin log E_m':>11} "
          f"{'phys log E_m':>12} {'end diff':>8} {'real time':>9} {'invalid':>7}  verdict")
    floor: float | None = None
    for label, plan, _ in plans:
        if plan is None or label not in PHYSICS:
            continue
        c = compare(plan, hill, at_timestep(
            SwarmOptions(particles=robots, target_speed_mps=speed_mps), timestep))
        floor = c.resolution.log_E_a
        k, p = c.kinematic, c.physics
        print(f"{label:<10} {_f(k.log_E_a):>11} {_f(p.log_E_a):>12} {_f(k.log_E_m):>11} "
              f"{_f(p.log_E_m):>12} {c.nominal_end_difference:>8.4f} "
              f"{p.realtime_factor:>8.1f}x {len(p.invalid):>7}  {c.verdict.value}")
        record_comparison(c, hill, out / PHYSICS[label])
        if PHYSICS[label] == "demo.rrd":
            draw_comparison(c, hill, out / "demo.png")
    print("verdict: agrees (|d log| <= 0.15), below_resolution (physics confirms the "
          "convergence down to its floor"
          + ("" if floor is None else f", log E_a {floor:+.2f}") + ") or disagrees")
    print(f"\nrecordings written: {', '.join(f'{out_dir}/{v}' for v in PHYSICS.values())}")
    print(f"open with: rerun {out_dir}/demo.rrd; the static figure: {out_dir}/demo.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
