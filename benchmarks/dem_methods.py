"""Planner success on a DEM, pair by pair: each method through ``plan_method`` on the
experiment's seeded pairs (``experiment_pairs``, seed 0; RRT seed = pair index), then
``simulate``; prints the status, the time, whether T-OPT's retry from B-RRT ran
(``fallback``, ``first_status``) and whether the nominal robot ends in its goal square.
As ``convnav experiment`` does, a T-OPT method's shapes are built before its first pair on
each grid (``Topt.prepare``, ``convnav.topt.coarse``; the time printed apart) unless
``--no-prepare``.

    .venv/bin/python benchmarks/dem_methods.py [--method m2] [--first 0] [--pairs 10]
        [--hill SPEC.json] [--no-prepare]
        (default hill: matplotlib's Jacksboro crop [20, 71, 220, 271])
"""

from __future__ import annotations

import argparse
import time

from convnav.dem import jacksboro_spec
from convnav.hill import hill_from_spec
from convnav.methods import plan_method, topt_preset
from convnav.plancmd import load_hill
from convnav.simulate import SimulationError, simulate
from convnav.topt import Topt
from convnav.topt.coarse import split_grid
from convnav.topt.presets import TOPT_PRESETS
from convnav.trials import experiment_pairs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="m2")
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--pairs", type=int, default=10)
    ap.add_argument("--hill", default=None)
    ap.add_argument("--no-prepare", action="store_true")
    args = ap.parse_args()
    hill = load_hill(args.hill) if args.hill else hill_from_spec(
        jacksboro_spec([20, 71, 220, 271]))
    pairs = experiment_pairs(hill, args.first + args.pairs, seed=0)
    solver = Topt(hill)
    preset = topt_preset(args.method)
    grids: set[int] = set()
    in_goal = 0
    for i in range(args.first, args.first + args.pairs):
        if preset is not None and not args.no_prepare:  # each pair's grid (topt.coarse)
            options = split_grid(hill, pairs[i][0], pairs[i][1], TOPT_PRESETS[preset])
            if options.grid.n not in grids:
                grids.add(options.grid.n)
                print(f"prepare {args.method} at N = {options.grid.n}: "
                      f"{solver.prepare(options):.1f} s", flush=True)
        t0 = time.perf_counter()
        r = plan_method(args.method, hill, *pairs[i], seed=i, topt=solver)
        st = r.stats
        msg = (f"pair {i}: {args.method} {r.status} time {r.time_s:.1f} s (wall "
               f"{time.perf_counter() - t0:.1f} s), fallback {st.get('fallback')}, first "
               f"{st.get('first_status')}")
        if r.plan is not None:
            try:
                reached = simulate(r.plan, hill, particles=3).goal_reached
            except SimulationError as exc:
                reached, msg = False, f"{msg}, simulate: {exc}"
            in_goal += bool(reached)
            msg += f", goal reached {reached}"
        print(msg, flush=True)
    print(f"{args.method}: {in_goal} of {args.pairs} pairs in goal")


if __name__ == "__main__":
    main()
