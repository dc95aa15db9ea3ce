"""Benchmark: kinematic simulation of a 49-segment plan with 40 particles at rtol 1e-8.

Prints, in one run on the same plans, the median time of ``convnav.simulate`` and of a
naive baseline that integrates each particle separately with ``solve_ivp`` per segment,
and their ratio. Target (issue 2): <= 50 ms per plan.

    .venv/bin/python benchmarks/simulate.py [--plans 10] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy.integrate import solve_ivp

from convnav.controller import power_field
from convnav.hill import PaperHill
from convnav.plan import Plan
from convnav.planners.shortest import straight_line_plan
from convnav.simulate import circle_particles, simulate


def naive(plan: Plan, hill: PaperHill, particles: int = 40, rtol: float = 1e-8) -> np.ndarray:
    """Each robot on its own, one solve_ivp call per segment: the obvious loop."""
    pts = np.vstack([np.asarray(plan.start)[None],
                     circle_particles(np.asarray(plan.start), plan.radius, particles)])
    s = plan.segments
    ends = []
    for q in pts:
        y = q.copy()
        for k in range(len(s)):
            th, p, al = s.theta[k], s.p[k], s.alpha[k]
            sol = solve_ivp(lambda _t, z, th=th, p=p, al=al: power_field(hill, z, th, p, al),
                            (0.0, s.duration[k]), y, method="RK45", rtol=rtol, atol=1e-10)
            y = sol.y[:, -1]
        ends.append(y)
    return np.array(ends)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plans", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    hill = PaperHill()
    rng = np.random.default_rng(0)
    plans = []
    for _ in range(args.plans):
        a, b = hill.domain.sample(rng, 2)
        plans.append(straight_line_plan(hill, a, b))
    fast, slow = [], []
    for plan in plans:
        for _ in range(args.repeats):
            t = time.perf_counter()
            res = simulate(plan, hill)
            fast.append(time.perf_counter() - t)
        t = time.perf_counter()
        ends = naive(plan, hill)
        slow.append(time.perf_counter() - t)
        assert np.max(np.abs(ends[1:] - res.particle_ends)) < 1e-5
    mf, ms = statistics.median(fast), statistics.median(slow)
    print(f"plans: {len(plans)} x {len(plans[0].segments)} segments, 40 particles, rtol 1e-8")
    print(f"convnav.simulate  median {mf * 1e3:8.1f} ms per plan   (target <= 50 ms)")
    print(f"naive per-particle median {ms * 1e3:8.1f} ms per plan")
    print(f"speed-up (naive / convnav): {ms / mf:.1f}x")


if __name__ == "__main__":
    main()
