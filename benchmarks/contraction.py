"""Benchmark: curvature cells and certificates on the experiment's pairs, and the D_m < 0
planners on random same-cell pairs.

Prints: the cells of the paper hill and the time to build them; how many of the experiment's
200 pairs (seed 0) a certificate ends, by reason, and the time per certificate; how many
same-cell pairs the cell map finds a contracting path for; then m5, m6 and m7 on the
first K same-cell pairs of another seed, each checked path-wise by the simulator.

    .venv/bin/python benchmarks/contraction.py [--pairs 200] [--seed 0]
                                               [--random-seed 2026] [--random-pairs 3]
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

from convnav.cellpath import cell_map_path
from convnav.contraction import certify, curvature_cells
from convnav.hill import PaperHill
from convnav.methods import plan_method
from convnav.simulate import simulate
from convnav.topt import Topt
from convnav.trials import random_pairs

BOUNDS = (0.0, 2.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--random-seed", type=int, default=2026)
    ap.add_argument("--random-pairs", type=int, default=3)
    args = ap.parse_args()
    hill = PaperHill()
    t = time.perf_counter()
    cells = curvature_cells(hill)
    print(f"paper hill: {cells.n_cells} curvature cells on a {cells.x.size} x {cells.y.size} "
          f"lattice (spacing {cells.spacing:g}), built in {time.perf_counter() - t:.3f} s")
    pairs = random_pairs(hill, args.pairs, args.seed)
    t = time.perf_counter()
    certs = [certify(hill, s, g, 0.05, BOUNDS, cells) for s, g in pairs]
    per = (time.perf_counter() - t) / len(pairs)
    reasons = Counter(c.reason for c in certs if c is not None)
    same = [i for i, c in enumerate(certs) if c is None]
    print(f"{args.pairs} pairs (seed {args.seed}): {sum(reasons.values())} certified "
          f"{dict(reasons)}, {per * 1e3:.2f} ms per pair; {len(same)} with start and goal "
          "in one cell")
    t = time.perf_counter()
    found = sum(cell_map_path(hill, pairs[i][0], pairs[i][1], 0.05, BOUNDS, cells=cells)
                is not None for i in same)
    print(f"cell map: a contracting path for {found} of the {len(same)} same-cell pairs "
          f"({(time.perf_counter() - t) / max(len(same), 1):.3f} s per pair)")
    others = [(s, g) for s, g in random_pairs(hill, 400, args.random_seed)
              if certify(hill, s, g, 0.05, BOUNDS, cells) is None][: args.random_pairs]
    topt = Topt(hill)
    print(f"first {len(others)} same-cell pairs of seed {args.random_seed}: path-wise success")
    for k, (s, g) in enumerate(others):
        cells_txt = []
        for m in ("m5", "m6", "m7"):
            out = plan_method(m, hill, s, g, seed=k, topt=topt)
            sim = simulate(out.plan, hill) if out.plan is not None else None
            good = out.success and sim is not None and sim.path_contracting
            cells_txt.append(f"{m} {'yes' if good else 'no '} {out.time_s:6.2f} s"
                             + (f" (path_max_D_m {sim.path_max_D_m:+.1e})" if sim else ""))
        print(f"  ({s[0]:+.3f}, {s[1]:.3f}) -> ({g[0]:+.3f}, {g[1]:.3f}): "
              + "; ".join(cells_txt))


if __name__ == "__main__":
    main()
