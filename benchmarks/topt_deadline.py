"""Wall time of whole T-OPT methods on the Jacksboro crop against their time limit: each
method (``convnav.methods.solve_topt``, the retry from B-RRT included) on the
experiment's first seeded pairs (``convnav.trials.experiment_pairs``, seed 0), each
method in a fresh ``Topt`` on a fresh hill so that its NLP builds are counted, as in a
``convnav plan`` process. Prints per method and pair the wall seconds, the limit, the
status, and the solve and build seconds the result reports. The deadline
(``convnav.topt.deadline``) is what keeps the wall time near the limit.

    .venv/bin/python benchmarks/topt_deadline.py [--methods m2,m8] [--pairs 1]
"""

from __future__ import annotations

import argparse
import time

from convnav.dem import jacksboro_spec
from convnav.hill import hill_from_spec
from convnav.methods import solve_topt
from convnav.topt import Topt
from convnav.topt.presets import TOPT_PRESETS
from convnav.trials import experiment_pairs

CROP = [20, 71, 220, 271]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", default="m2,m8")
    ap.add_argument("--pairs", type=int, default=1)
    args = ap.parse_args()
    pairs = experiment_pairs(hill_from_spec(jacksboro_spec(CROP)), args.pairs, seed=0)
    print(f"{'method':<7}{'pair':>5}{'wall s':>9}{'limit s':>9}  {'status':<16}"
          f"{'solve s':>8}{'build s':>9}  fallback")
    for name in args.methods.split(","):
        options = TOPT_PRESETS[name]
        for i, (start, goal) in enumerate(pairs):
            solver = Topt(hill_from_spec(jacksboro_spec(CROP)))
            t = time.perf_counter()
            res, info = solve_topt(solver, start, goal, options, seed=i, method=name)
            wall = time.perf_counter() - t
            print(f"{name:<7}{i:>5}{wall:>9.1f}{options.time_limit:>9g}  "
                  f"{res.status.value:<16}{res.solve_time_s:>8.1f}{res.build_time_s:>9.1f}  "
                  f"{info or '-'}")


if __name__ == "__main__":
    main()
