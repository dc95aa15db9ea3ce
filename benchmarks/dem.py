"""Planning and simulating on a real DEM against the paper hill, side by side in one run.

The DEM is matplotlib's Jacksboro SRTM crop (docs/hills.md) unless --hill SPEC.json names
another. Pairs: the experiment's (``convnav.trials.experiment_pairs``, seed 0) on each hill.

* simulate: the straight-line plan (49 segments, N = 50) of each pair, simulated with 40
  particles; median wall time and mean evaluations per hill and the ratio (target: DEM at
  most 2x the paper's), with the DEM's spline evaluated by numpy and by the compiled loop
  (``convnav.cspline``, built in a fresh private cache folder); beside them the paper hill
  sampled on a grid of the DEM's shape (compiled spline, the paper's pairs), which tells
  the spline's cost from the terrain's;
* methods: m1, m2, m8 (T-OPT) and m3 (B-RRT) on the first --method-pairs pairs of each hill:
  success, plans that end in their goal square, median time, and the longest run against the
  method's own time limit; the ratio of T-OPT m2's median solve (target: at most 3x).

    .venv/bin/python benchmarks/dem.py [--pairs 20] [--method-pairs 10] [--hill SPEC.json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from typing import Any

import numpy as np

from convnav.ccache import SPLINE_ENV
from convnav.dem import jacksboro_spec
from convnav.grid_hill import GridHill
from convnav.hill import Hill, PaperHill, hill_from_spec
from convnav.methods import plan_method
from convnav.plancmd import load_hill
from convnav.planners.shortest import straight_line_plan
from convnav.simulate import SimulationError, simulate
from convnav.trials import experiment_pairs

METHODS = ("m1", "m2", "m8", "m3")
CROP = [20, 71, 220, 271]


def _paper_grid(shape: tuple[int, int]) -> GridHill:
    """The paper hill sampled on a grid of ``shape`` (ny, nx) over its own domain."""
    paper, d = PaperHill(), PaperHill().domain
    xs, ys = np.meshgrid(np.linspace(d.x_min, d.x_max, shape[1]),
                         np.linspace(d.y_min, d.y_max, shape[0]))
    return GridHill(paper.height(np.stack([xs, ys], -1)), (d.x_min, d.x_max),
                    (d.y_min, d.y_max))


def _simulate_times(hill: Hill, pairs: Any) -> tuple[list[float], int, list[int]]:
    """Simulation times of the straight lines that stay off flat ground, how many reach it
    (those end in an error, and are left out of the times), and the evaluations."""
    out, flat, evaluations = [], 0, []
    for start, goal in pairs:
        plan = straight_line_plan(hill, start, goal)
        t = time.perf_counter()
        try:
            evaluations.append(simulate(plan, hill).n_evaluations)
        except SimulationError:
            flat += 1
            continue
        out.append(time.perf_counter() - t)
    return out, flat, evaluations


def _methods(hill: Hill, pairs: Any) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for m in METHODS:
        ok = goal = 0
        times = []
        for i, (start, goal_pt) in enumerate(pairs):
            res = plan_method(m, hill, start, goal_pt, seed=i)
            times.append(res.time_s)
            if res.success and res.plan is not None:
                ok += 1
                try:
                    goal += bool(simulate(res.plan, hill, particles=3).goal_reached)
                except SimulationError:  # the executed robot reached flat ground: not in goal
                    pass
        out[m] = {"ok": ok, "goal": goal, "n": len(pairs),
                  "median_s": statistics.median(times), "max_s": max(times)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=20)
    ap.add_argument("--method-pairs", type=int, default=10)
    ap.add_argument("--hill", default=None)
    args = ap.parse_args()
    os.environ.pop(SPLINE_ENV, None)

    def dem_hill() -> Hill:
        return load_hill(args.hill) if args.hill else hill_from_spec(jacksboro_spec(CROP))

    dem = dem_hill()
    hills = {"paper": PaperHill(), "dem": dem}
    pairs = {k: experiment_pairs(h, args.pairs, seed=0) for k, h in hills.items()}
    with tempfile.TemporaryDirectory() as cache:
        os.environ[SPLINE_ENV] = cache
        compiled = dem_hill()
        if not isinstance(compiled, GridHill):
            raise SystemExit(f"--hill: a grid or DEM hill, got {type(compiled).__name__}")
        grid = _paper_grid(compiled.shape)
        del os.environ[SPLINE_ENV]
        runs = {k: _simulate_times(h, pairs[k]) for k, h in hills.items()}
        runs["dem compiled"] = _simulate_times(compiled, pairs["dem"])
        runs["paper grid"] = _simulate_times(grid, pairs["paper"])
    sim = {k: statistics.median(times) for k, (times, _, _) in runs.items()}
    ev = {k: statistics.mean(e) for k, (_, _, e) in runs.items()}
    print(f"simulate, straight line (49 segments, 40 particles), {args.pairs} pairs: median "
          f"paper {sim['paper']:.3f} s, DEM {sim['dem']:.3f} s (ratio "
          f"{sim['dem'] / sim['paper']:.2f}), DEM with the compiled spline "
          f"{sim['dem compiled']:.3f} s (ratio {sim['dem compiled'] / sim['paper']:.2f}; "
          f"target <= 2); straight lines that reach flat ground, left out: paper "
          f"{runs['paper'][1]}, DEM {runs['dem'][1]}")
    print(f"evaluations per plan: paper {ev['paper']:.0f}, DEM {ev['dem compiled']:.0f} (ratio "
          f"{ev['dem compiled'] / ev['paper']:.2f}); the paper hill as a {grid.shape[0]} x "
          f"{grid.shape[1]} grid (compiled spline): {sim['paper grid']:.3f} s (ratio "
          f"{sim['paper grid'] / sim['paper']:.2f}), {ev['paper grid']:.0f} evaluations")
    if args.method_pairs <= 0:
        return
    res = {k: _methods(h, pairs[k][:args.method_pairs]) for k, h in hills.items()}
    print(f"methods on the first {args.method_pairs} pairs of each hill:")
    print(f"{'method':6} {'hill':5} {'success':>8} {'in goal':>8} {'median s':>9} {'max s':>8}")
    for m in METHODS:
        for k in hills:
            r = res[k][m]
            print(f"{m:6} {k:5} {r['ok']:>4}/{r['n']:<3} {r['goal']:>4}/{r['n']:<3} "
                  f"{r['median_s']:>9.3f} {r['max_s']:>8.2f}")
    ratio = res["dem"]["m2"]["median_s"] / res["paper"]["m2"]["median_s"]
    print(f"T-OPT m2 median solve, DEM / paper: {ratio:.1f} (target <= 3)")


if __name__ == "__main__":
    main()
