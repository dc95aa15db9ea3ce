"""Benchmark: what a rerun recording adds to a comparison's wall time, and its size.

For each fixed plan of tests/data, side by side in this process: the comparison
(``validation.compare.compare``, 40 particles) and then its recording
(``validation.record.record_comparison``). Target: recording adds <= 20% of the
comparison's wall time; a demo recording stays under 50 MB.

    .venv/bin/python benchmarks/record.py [--repeat 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from convnav.planfile import read_plan
from validation.compare import compare
from validation.record import record_comparison

DATA = Path(__file__).resolve().parent.parent / "tests" / "data"
PLANS = ("straight_p2", "convergent_topt_m2", "jagged_rrt_m3", "divergent_straight")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    ratios = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in PLANS:
            plan = read_plan(DATA / f"{name}.json")
            hill = plan.build_hill()
            for k in range(args.repeat):
                t0 = time.perf_counter()
                cmp = compare(plan, hill)
                t1 = time.perf_counter()
                out = record_comparison(cmp, hill, Path(tmp) / f"{name}_{k}.rrd")
                t2 = time.perf_counter()
                ratios.append((t2 - t1) / (t1 - t0))
                print(f"{name:20} compare {t1 - t0:6.2f} s  record {t2 - t1:5.2f} s  "
                      f"overhead {100 * ratios[-1]:5.1f}%  size {out.stat().st_size / 1e6:.2f} MB",
                      flush=True)
    print(f"recording overhead: median {100 * np.median(ratios):.1f}%, max "
          f"{100 * max(ratios):.1f}% of the comparison's wall time (target <= 20%)")


if __name__ == "__main__":
    main()
