"""The RRT kernels' build and call times, with the hill's evaluations shared by construction
(the default, ``convnav.planners.compiled._Shared``) against CasADi's common-subexpression
elimination over the whole kernels (the baseline: ``ca.cse`` on each of the same kernels;
before, every kernel was built so, and each power's flow of a branch separately, which
took 13-14 s to build on the crop), side by side in one run, on the paper hill and on the
Jacksboro crop. Prints per hill and way the seconds to build one search's set (``warm``:
40 candidates, every steering and branch size) and the best of 7 timings of 100 calls of
the candidate and branch kernels, then the ratios. The outputs of both ways are compared
too (they are the same numbers). On closed-form hills the default keeps ``ca.cse`` on top
of the sharing (it costs under a second there); the row "shared" leaves it out.

    .venv/bin/python benchmarks/rrt_kernels.py
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from convnav.dem import jacksboro_spec
from convnav.hill import PaperHill, hill_from_spec
from convnav.planners.compiled import CompiledKernels

CROP = [20, 71, 220, 271]
CANDIDATES = 40


def _timed(k: CompiledKernels, q: Any, length: float, target: Any) -> tuple[list[float], Any]:
    rng = np.random.default_rng(0)
    th, p = rng.uniform(-3, 3, CANDIDATES), rng.uniform(0, 2, CANDIDATES)
    nodes = q + rng.uniform(-1, 1, (9, 2)) * length * 3
    box = (-1e4, 1e4, -1e4, 1e4)
    best = [np.inf, np.inf]
    for _ in range(7):
        t = time.perf_counter()
        for _ in range(100):
            cand = k.candidates(q, th, p, length, target, 0.5, box, 3.0)
        best[0] = min(best[0], (time.perf_counter() - t) * 10)
        t = time.perf_counter()
        for _ in range(100):
            branch = k.branches(nodes, th[:9], np.full(9, length), np.array([0.0, 1.0, 2.0]))
        best[1] = min(best[1], (time.perf_counter() - t) * 10)
    return best, (*cand, *branch)


def main() -> None:
    hills = [("paper hill", PaperHill(), np.array([0.1, 1.0]), 0.1, np.array([0.3, 1.2])),
             ("Jacksboro crop", hill_from_spec(jacksboro_spec(CROP)),
              np.array([1500.0, 1500.0]), 30.0, np.array([1600.0, 1700.0]))]
    print(f"{'hill':<16}{'way':<10}{'build s':>9}{'cand ms':>9}{'branch ms':>11}")
    for name, hill, q, length, target in hills:
        rows = {}
        for way in ("shared", "cse"):
            t = time.perf_counter()
            k = CompiledKernels(hill)
            k._cse = way == "cse"  # the baseline: whole-kernel elimination
            k.warm(CANDIDATES)
            build = time.perf_counter() - t
            (cand, branch), out = _timed(k, q, length, target)
            rows[way] = (build, cand, branch, out)
            print(f"{name:<16}{way:<10}{build:>9.2f}{cand:>9.3f}{branch:>11.3f}")
        same = all(np.array_equal(a, b, equal_nan=True)
                   for a, b in zip(rows["shared"][3], rows["cse"][3], strict=True))
        s, c = rows["shared"], rows["cse"]
        print(f"{name:<16}cse/shared: build {c[0] / s[0]:.1f}x, candidates {c[1] / s[1]:.2f}x,"
              f" branches {c[2] / s[2]:.2f}x; same outputs: {same}")


if __name__ == "__main__":
    main()
