"""Planning and simulating on a real DEM against the paper hill, side by side in one run.

The DEM is matplotlib's Jacksboro SRTM crop (docs/hills.md) unless --hill SPEC.json names
another. Pairs: the experiment's (``convnav.trials.experiment_pairs``, seed 0) on each hill.

* simulate: the straight-line plan (49 segments, N = 50) of each pair, simulated with 40
  particles, each timed as the least of --repeats runs, interleaved plan by plan over the
  hills (this machine's speed varies up to 2x from minute to minute); median wall time and
  mean evaluations per hill and the ratio (target: DEM at most 2x the paper's), with the
  DEM's spline evaluated by the compiled loop (the default, ``convnav.cspline``, built in a
  fresh private cache folder) and by numpy (CONVNAV_SPLINE_CODEGEN=off); beside them the
  paper hill sampled on a grid of the DEM's shape (compiled spline, the paper's pairs),
  which tells the spline's cost from the terrain's;
* methods: m1, m2, m8 (T-OPT) and m3 (B-RRT) on the first --method-pairs pairs of each hill:
  success, plans that end in their goal square, median time, and the longest run against the
  method's own time limit; the ratio of T-OPT m2's median solve (target: at most 3x).

    .venv/bin/python benchmarks/dem.py [--pairs 20] [--method-pairs 10] [--repeats 5]
                                       [--hill SPEC.json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path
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


def _simulate_times(cases: dict[str, tuple[Hill, Any]], repeats: int
                    ) -> dict[str, tuple[list[float], int, list[int]]]:
    """Per case (hill, pairs): the simulation times of the straight lines that stay off flat
    ground, each the least of ``repeats`` runs, interleaved plan by plan over the cases so
    that a slow spell of the machine falls on all of them alike; how many reach flat ground
    (those end in an error, and are left out of the times); the evaluations."""
    plans = {k: [straight_line_plan(h, s, g) for s, g in pairs] for k, (h, pairs) in
             cases.items()}
    best: dict[str, dict[int, float]] = {k: {} for k in cases}
    flat = dict.fromkeys(cases, 0)
    evaluations: dict[str, list[int]] = {k: [] for k in cases}
    for r in range(repeats):
        for i in range(max(len(v) for v in plans.values())):
            for k, (hill, _) in cases.items():
                if i >= len(plans[k]) or (r and i not in best[k]):
                    continue
                plan = plans[k][i]
                t = time.perf_counter()
                try:
                    n = simulate(plan, hill).n_evaluations
                except SimulationError:
                    flat[k] += 1
                    continue
                dt = time.perf_counter() - t
                best[k][i] = min(best[k].get(i, dt), dt)
                if not r:
                    evaluations[k].append(n)
    return {k: (list(best[k].values()), flat[k], evaluations[k]) for k in cases}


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
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    def dem_hill() -> Hill:
        return load_hill(args.hill) if args.hill else hill_from_spec(jacksboro_spec(CROP))

    os.environ[SPLINE_ENV] = "off"
    numpy_dem = dem_hill()
    cache = tempfile.TemporaryDirectory()  # kept to the end: planners build hills too
    # the default evaluator (compiled), built afresh in a private folder
    os.environ[SPLINE_ENV] = str(Path(cache.name, "spline"))
    dem = dem_hill()
    if not isinstance(dem, GridHill) or dem.spline._ctable is None:
        raise SystemExit("--hill: a grid or DEM hill whose spline compiles (a C compiler)")
    grid = _paper_grid(dem.shape)
    hills: dict[str, Hill] = {"paper": PaperHill(), "dem": dem}
    pairs = {k: experiment_pairs(h, args.pairs, seed=0) for k, h in hills.items()}
    runs = _simulate_times({"paper": (hills["paper"], pairs["paper"]),
                            "dem numpy": (numpy_dem, pairs["dem"]),
                            "dem": (dem, pairs["dem"]),
                            "paper grid": (grid, pairs["paper"])}, args.repeats)
    sim = {k: statistics.median(times) for k, (times, _, _) in runs.items()}
    ev = {k: statistics.mean(e) for k, (_, _, e) in runs.items()}
    print(f"simulate, straight line (49 segments, 40 particles), {args.pairs} pairs, least of "
          f"{args.repeats} interleaved runs each: median paper {sim['paper']:.3f} s, DEM "
          f"{sim['dem']:.3f} s (compiled spline, the default; ratio "
          f"{sim['dem'] / sim['paper']:.2f}; target <= 2), DEM with numpy "
          f"({SPLINE_ENV}=off) {sim['dem numpy']:.3f} s (ratio "
          f"{sim['dem numpy'] / sim['paper']:.2f}); straight lines that reach flat ground, left "
          f"out: paper {runs['paper'][1]}, DEM {runs['dem'][1]}")
    print(f"evaluations per plan: paper {ev['paper']:.0f}, DEM {ev['dem']:.0f} (ratio "
          f"{ev['dem'] / ev['paper']:.2f}); the paper hill as a {grid.shape[0]} x "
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
