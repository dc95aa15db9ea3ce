"""T-OPT's NLP on a DEM by cell against through CasADi's B-spline node, side by side in one
run: the same solves (``Topt.solve``, no retry) on the experiment's seeded pairs of the
Jacksboro crop (``convnav.trials.experiment_pairs``, seed 0), once with the NLP built by
cell (``convnav.symbolic.CellHillFunctions``, the default on grid hills) and once
differentiated through the B-spline node (the baseline: the cell functions switched off).
Prints per pair the status, iterations, solve and build seconds of each, and the medians of
the solve time per iteration and their ratio; the paper hill's per-iteration time beside.
The two forms differ in the last bits (5e-12), so on hard pairs IPOPT's paths part and the
iteration counts differ: compare the time per iteration, and the statuses.

    .venv/bin/python benchmarks/topt_cells.py [--method m1] [--pairs 8] [--time-limit 30]
"""

from __future__ import annotations

import argparse
import statistics
from dataclasses import replace
from typing import Any
from unittest import mock

from convnav.dem import jacksboro_spec
from convnav.hill import PaperHill, hill_from_spec
from convnav.topt import Topt
from convnav.topt.presets import topt_preset
from convnav.trials import experiment_pairs

CROP = [20, 71, 220, 271]


def _solve(hill: Any, pairs: Any, options: Any) -> list[Any]:
    solver = Topt(hill)
    return [solver.solve(start, goal, options) for start, goal in pairs]


def _per_iteration(results: list[Any]) -> float:
    return statistics.median(r.solve_time_s / max(r.iterations, 1) for r in results)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="m1")
    ap.add_argument("--pairs", type=int, default=8)
    ap.add_argument("--time-limit", type=float, default=30.0)
    args = ap.parse_args()
    options = replace(topt_preset(args.method), time_limit=args.time_limit)
    dem = hill_from_spec(jacksboro_spec(CROP))
    pairs = experiment_pairs(dem, args.pairs, seed=0)
    cells = _solve(dem, pairs, options)
    with mock.patch("convnav.topt.solve.cell_functions", lambda hill: None):
        spline = _solve(dem, pairs, options)
    paper = _solve(PaperHill(), experiment_pairs(PaperHill(), args.pairs, seed=0), options)
    print(f"{args.method} on the Jacksboro crop {CROP}, {args.pairs} pairs, time limit "
          f"{args.time_limit:g} s: by cell | through the B-spline node")
    for i, (a, b) in enumerate(zip(cells, spline, strict=True)):
        print(f"pair {i}: {a.status.value:15} {a.iterations:5d} it {a.solve_time_s:6.1f} s "
              f"build {a.build_time_s:4.1f} s | {b.status.value:15} {b.iterations:5d} it "
              f"{b.solve_time_s:6.1f} s build {b.build_time_s:4.1f} s")
    ca_, sp_, pa_ = (_per_iteration(r) for r in (cells, spline, paper))
    print(f"median solve time per iteration: by cell {1e3 * ca_:.1f} ms, B-spline node "
          f"{1e3 * sp_:.1f} ms (ratio {sp_ / ca_:.2f}), paper hill {1e3 * pa_:.2f} ms")
    for name, res in (("by cell", cells), ("B-spline node", spline)):
        ok = sum(r.feasible for r in res)
        med = statistics.median(r.solve_time_s for r in res)
        print(f"{name}: feasible {ok}/{len(res)}, median solve {med:.1f} s, build (all "
              f"shapes) {sum(r.build_time_s for r in res):.1f} s")


if __name__ == "__main__":
    main()
