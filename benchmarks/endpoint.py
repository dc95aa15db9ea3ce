"""Benchmark: T-OPT's end-point objective (m2e) against the paper's cost (m2) and B-RRT (m3).

For each w_max given, on the same seeded pairs: feasible count, mean log E_m and its share
of pairs below m3's (paired, Wilcoxon p), mean log E_a against m2's, mean path length over
m2's, and the median solve time over m2's, all measured side by side in this process.

    .venv/bin/python benchmarks/endpoint.py [--pairs 12] [--seed 7] [--w-max 0.015,0.0165,0.02]
                                            [--base m2e]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
from scipy.stats import wilcoxon

from convnav.hill import PaperHill
from convnav.methods import plan_method
from convnav.simulate import simulate
from convnav.topt import Topt
from convnav.topt.presets import TOPT_PRESETS
from convnav.topt.problem import ToptOptions
from convnav.trials import random_pairs

REFERENCES = {"m2e": ("m2", "m3"), "m8e": ("m8", "m10")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=12)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--w-max", default="0.015,0.0165,0.02")
    ap.add_argument("--base", choices=sorted(REFERENCES), default="m2e")
    args = ap.parse_args()
    hill = PaperHill()
    topt = Topt(hill)
    pairs = random_pairs(hill, args.pairs, args.seed)
    paper, rrt = REFERENCES[args.base]

    def run(method: str, options: ToptOptions | None = None) -> list[tuple[float, ...] | None]:
        out: list[tuple[float, ...] | None] = []
        for i, (s, g) in enumerate(pairs):
            if options is None:
                res = plan_method(method, hill, s, g, seed=i, topt=topt)
                plan, seconds = res.plan, res.time_s
            else:
                r = topt.solve(s, g, options)
                plan, seconds = (r.plan if r.feasible else None), r.solve_time_s
            sim = simulate(plan, hill) if plan is not None else None
            out.append(None if sim is None or not sim.goal_reached else
                       (sim.log_E_m, sim.log_E_a, sim.path_length, seconds))
        return out

    base, ref = run(paper), run(rrt)
    print(f"{args.pairs} pairs (seed {args.seed}); {args.base} against {paper} and {rrt}")
    for w in (float(x) for x in args.w_max.split(",")):
        opts = TOPT_PRESETS[args.base]
        res = run(args.base, replace(opts, weights=replace(opts.weights, endpoint_max=w)))
        both = [i for i in range(len(pairs)) if res[i] is not None and base[i] is not None]
        paired = [i for i in range(len(pairs)) if res[i] is not None and ref[i] is not None]
        d = np.array([res[i][0] - ref[i][0] for i in paired])  # type: ignore[index]
        p = wilcoxon(d).pvalue if d.size > 1 and np.any(d != 0) else float("nan")

        def mean(rows: list, k: int, idx: list[int]) -> float:
            return float(np.mean([rows[i][k] for i in idx]))

        def mean_med(rows: list, idx: list[int]) -> float:
            return float(np.median([rows[i][3] for i in idx]))

        print(f"  w_max {w:g}: feasible {sum(r is not None for r in res)}/{len(pairs)}; "
              f"log E_m {mean(res, 0, paired):+.3f} vs {rrt} {mean(ref, 0, paired):+.3f}, "
              f"lower in {np.mean(d < 0):.0%} (Wilcoxon p {p:.2g}); log E_a "
              f"{mean(res, 1, both):+.3f} vs {paper} {mean(base, 1, both):+.3f}; length / "
              f"{paper} {mean(res, 2, both) / mean(base, 2, both):.3f}; median time / {paper} "
              f"{mean_med(res, both) / mean_med(base, both):.2f}")


if __name__ == "__main__":
    main()
