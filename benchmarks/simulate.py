"""Benchmark: kinematic simulation of a 49-segment plan with 40 particles at rtol 1e-8.

Prints, in one run on the same plans, the median time of ``convnav.simulate``, of the same
call with every integration's first step chosen afresh by scipy (``carry_step=False``, the
simulator before 2026-12-22) and of a naive baseline that integrates each particle
separately with ``solve_ivp`` per segment, with the evaluations per plan and the ratios.
Target (issue 2): <= 50 ms per plan.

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
    fast: list[float] = []
    fresh: list[float] = []
    slow: list[float] = []
    evaluations: dict[bool, list[int]] = {True: [], False: []}
    for plan in plans:
        for _ in range(args.repeats):
            for carry, times in ((True, fast), (False, fresh)):
                t = time.perf_counter()
                res = simulate(plan, hill, carry_step=carry)
                times.append(time.perf_counter() - t)
                evaluations[carry].append(res.n_evaluations)
        t = time.perf_counter()
        ends = naive(plan, hill)
        slow.append(time.perf_counter() - t)
        assert np.max(np.abs(ends[1:] - res.particle_ends)) < 1e-5
    mf, mr, ms = statistics.median(fast), statistics.median(fresh), statistics.median(slow)
    ef, er = (statistics.mean(evaluations[c]) for c in (True, False))
    print(f"plans: {len(plans)} x {len(plans[0].segments)} segments, 40 particles, rtol 1e-8")
    print(f"convnav.simulate  median {mf * 1e3:8.1f} ms per plan, {ef:6.0f} evaluations "
          "(target <= 50 ms)")
    print(f"fresh first steps median {mr * 1e3:8.1f} ms per plan, {er:6.0f} evaluations")
    print(f"naive per-particle median {ms * 1e3:8.1f} ms per plan")
    print(f"speed-up (fresh / convnav): {mr / mf:.2f}x; (naive / convnav): {ms / mf:.1f}x")


if __name__ == "__main__":
    main()
