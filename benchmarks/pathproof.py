"""The proof of D_m < 0 along the path (convnav.pathcheck): what it costs and what it says,
over the D_m methods' plans of the experiment's trials.

For m5, m6 and m7 on the experiment's pairs (seed 0, the first --trials): every plan the
method finds is simulated once with the proof and once without; the figures are the
successes, how many carry a proven path (zero unproven `path_contracting: true` is the
target), and the proof's share of the method's whole planning time (target: at most 20%).

    .venv/bin/python benchmarks/pathproof.py [--trials 200]
"""

from __future__ import annotations

import argparse
import time

from convnav.hill import PaperHill
from convnav.methods import plan_method
from convnav.simulate import simulate
from convnav.trials import experiment_pairs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200)
    args = ap.parse_args()
    hill = PaperHill()
    pairs = experiment_pairs(hill, args.trials, seed=0)
    print(f"{'method':6} {'found':>6} {'proven':>7} {'unproven true':>13} {'plan s':>8} "
          f"{'proof s':>8} {'share':>6}")
    for m in ("m5", "m6", "m7"):
        found = proven = bad = 0
        total = proof = 0.0
        for i, (start, goal) in enumerate(pairs):
            out = plan_method(m, hill, start, goal, seed=i)
            total += out.time_s
            if out.plan is None:
                continue
            found += 1
            t0 = time.perf_counter()
            with_proof = simulate(out.plan, hill, particles=3)
            t1 = time.perf_counter()
            simulate(out.plan, hill, particles=3, prove=False)
            proof += max((t1 - t0) - (time.perf_counter() - t1), 0.0)
            proven += with_proof.path_contraction == "proven"
            bad += bool(with_proof.path_contracting and with_proof.path_contraction != "proven")
        print(f"{m:6} {found:>6} {proven:>7} {bad:>13} {total:>8.1f} {proof:>8.2f} "
              f"{proof / total if total else 0.0:>6.1%}")


if __name__ == "__main__":
    main()
