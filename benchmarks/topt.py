"""Benchmark: T-OPT methods 1, 2, 5, 8, 9 over seeded random start/goal pairs.

Prints, beside the paper's Table 1 rows: success (converged + constraints hold at every
waypoint + executed robot in the goal square), mean log E_a and log E_m over successes,
mean J_accel and path length, median IPOPT solve time and its ratio to the paper's mean
time; the drift of both transcriptions (executed end vs optimized end) and m2's median
time against the paper's Euler transcription solved the same way; and the SCP and
SLSQP backends' times and objectives beside IPOPT's on a subset.

    .venv/bin/python benchmarks/topt.py [--pairs 200] [--seed 0] [--methods m1,m2,m5,m8,m9]
                                        [--backend-pairs 10] [--codegen DIR]
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace

import numpy as np

from convnav.hill import PaperHill
from convnav.metrics import acceleration_cost
from convnav.paper import TABLE1, mean_sd
from convnav.topt import Topt, Transcription
from convnav.topt.assess import assess
from convnav.topt.presets import topt_preset
from convnav.trials import random_pairs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--methods", default="m1,m2,m5,m8,m9")
    ap.add_argument("--backend-pairs", type=int, default=10)
    ap.add_argument("--codegen", default=None, metavar="DIR",
                    help="also time m2 with IPOPT's functions compiled into DIR")
    args = ap.parse_args()
    hill = PaperHill()
    topt = Topt(hill)
    pairs = random_pairs(hill, args.pairs, args.seed)
    grid = topt_preset("m2").grid
    print(f"T-OPT benchmark: {args.pairs} pairs (seed {args.seed}), N = {grid.n}, "
          f"dt = {grid.dt} s, IPOPT, exact transcription")
    header = (f"{'method':<6} {'S %':>6} {'paper':>6} {'log E_a':>16} {'paper':>7} "
              f"{'log E_m':>16} {'paper':>7} {'J_accel':>9} {'length':>7} {'med t s':>8} "
              f"{'paper s':>8} {'speed-up':>9} {'E_m<1':>6}")
    print(header)
    for name in args.methods.split(","):
        opts = topt_preset(name)
        topt.nlp(opts)  # build outside the timing
        ok, lea, lem, jac, lengths, times = 0, [], [], [], [], []
        em_below = 0
        for start, goal in pairs:
            res = topt.solve(start, goal, opts, method=name)
            times.append(res.solve_time_s)
            a = assess(res, hill, opts.mode)
            if a.success:
                ok += 1
                lea.append(a.simulation.log_E_a)
                lem.append(a.simulation.log_E_m)
                jac.append(acceleration_cost(res.plan, a.simulation.boundaries, hill))
                lengths.append(a.simulation.path_length)
                em_below += a.simulation.E_m < 1.0
        row = TABLE1[name]
        med = statistics.median(times)
        print(f"{name:<6} {100 * ok / len(pairs):>6.1f} {row.success:>6.1f} {mean_sd(lea):>16} "
              f"{row.log_ea[0]:>+7.2f} {mean_sd(lem):>16} {row.log_em[0]:>+7.3f} "
              f"{(np.mean(jac) if jac else float('nan')):>9.3g} "
              f"{(np.mean(lengths) if lengths else float('nan')):>7.3f} {med:>8.3f} "
              f"{row.time_s[0]:>8.3g} {row.time_s[0] / med:>8.0f}x {em_below:>3}/{ok:<3}")

    print("\nTranscription drift, m2 (|executed end - optimized final waypoint|), and solve "
          "time against the paper's Euler transcription (20) on the same pairs and grid:")
    base = topt_preset("m2")
    medians = {}
    for tr in (Transcription.EXACT, Transcription.EULER):
        opts = replace(base, transcription=tr)
        _, build = topt.nlp(opts)  # built once, outside the timing
        drifts, goals, solve_times = [], 0, []
        for start, goal in pairs:
            res = topt.solve(start, goal, opts)
            solve_times.append(res.solve_time_s)
            if not res.feasible:
                continue
            a = assess(res, hill, opts.mode)
            drifts.append(a.drift)
            goals += a.goal_reached
        medians[tr] = statistics.median(solve_times)
        print(f"  {tr.value:<6} median {np.median(drifts):.2e}, max {np.max(drifts):.2e}, "
              f"executed robot in goal {100 * goals / max(1, len(drifts)):.1f}% "
              f"of {len(drifts)} converged; median solve {medians[tr]:.3f} s "
              f"(NLP build {build:.2f} s, once)")
    print(f"  median m2 time / Euler transcription's: "
          f"{medians[Transcription.EXACT] / medians[Transcription.EULER]:.2f} (target <= 3)")
    if args.codegen:
        compiled = Topt(hill, codegen=args.codegen)
        print(f"\nCompiled IPOPT functions (cache {args.codegen}), m2 on the same pairs:")
        fast = {}
        for tr in (Transcription.EXACT, Transcription.EULER):
            opts = replace(base, transcription=tr)
            t = time.perf_counter()
            compiled.solve(pairs[0][0], pairs[0][1], opts)  # builds or loads: not timed
            build = time.perf_counter() - t
            fast[tr] = statistics.median(compiled.solve(s, g, opts).solve_time_s
                                         for s, g in pairs)
            print(f"  {tr.value:<6} median solve {fast[tr]:.4f} s against {medians[tr]:.4f} s "
                  f"interpreted ({medians[tr] / fast[tr]:.2f}x); first call {build:.1f} s")
        print(f"  compiled m2 / compiled Euler: "
              f"{fast[Transcription.EXACT] / fast[Transcription.EULER]:.2f}")

    n_b = min(args.backend_pairs, len(pairs))
    print(f"\nBackends on the first {n_b} pairs, m2 (objective; solve time):")
    print(f"  {'pair':>4} " + " ".join(f"{b:>24}" for b in ("ipopt", "scp", "slsqp")))
    for i in range(n_b):
        start, goal = pairs[i]
        cells = []
        for b in ("ipopt", "scp", "slsqp"):
            t = time.perf_counter()
            res = topt.solve(start, goal, base, backend=b)
            el = time.perf_counter() - t
            mark = "" if res.converged else f" [{res.status.value}]"
            cells.append(f"{res.objective:.6f} {el:6.2f}s{mark}")
        print(f"  {i:>4} " + " ".join(f"{c:>24}" for c in cells))


if __name__ == "__main__":
    main()
