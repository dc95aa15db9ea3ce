"""B-RRT's bias on each hill (``convnav.planners.bias``): the curvature rate (median
||H|| / |grad h| over the 96 x 96 drivable lattice, 1 / map unit), the bias scale, and the
unit-speed D_a that exp(b D_a) sees, |D_a| at 20000 seeded points of drivable ground with
uniform headings and powers in [0, 2] (median, 90th and 99th percentiles), in map units.
The paper hill and the Jacksboro crop by default, or the hill specs given.

    .venv/bin/python benchmarks/rrt_bias.py [SPEC.json ...]
"""

from __future__ import annotations

import argparse

import numpy as np

from convnav.dem import jacksboro_spec
from convnav.flat import planning_slope
from convnav.hill import Hill, PaperHill, hill_from_spec
from convnav.plancmd import load_hill
from convnav.planners.bias import bias_scale, curvature_rate
from convnav.scale import working_hill
from convnav.topt.problem import Mode
from convnav.topt.rough import executed_d

POINTS = 20000


def unit_speed_da(work: Hill, rng: np.random.Generator) -> np.ndarray:
    """|D_a| per unit length at seeded drivable points, headings and powers."""
    d = work.domain
    q = np.stack([rng.uniform(d.x_min, d.x_max, POINTS),
                  rng.uniform(d.y_min, d.y_max, POINTS)], -1)
    slope = np.linalg.norm(work.gradient(q), axis=-1)
    q = q[(slope >= planning_slope(work)) & (slope > 0.0)]
    theta, p = rng.uniform(-np.pi, np.pi, len(q)), rng.uniform(0.0, 2.0, len(q))
    return np.abs(executed_d(work, q, theta, p, np.ones(len(q)), Mode.DA))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("specs", nargs="*", help="hill spec files (default: the Jacksboro crop)")
    args = parser.parse_args()
    hills: list[tuple[str, Hill]] = [("paper", PaperHill())]
    if args.specs:
        hills += [(spec, load_hill(spec)) for spec in args.specs]
    else:
        hills.append(("jacksboro crop", hill_from_spec(jacksboro_spec([20, 71, 220, 271]))))
    for name, hill in hills:
        work, s = working_hill(hill)
        da = unit_speed_da(work, np.random.default_rng(0))
        p50, p90, p99 = np.percentile(da, [50, 90, 99])
        print(f"{name}: map scale {s:.4g}, curvature rate {curvature_rate(work):.4g}, "
              f"bias scale {bias_scale(work):.4g}; |D_a| at unit speed median {p50:.3g}, "
              f"90% {p90:.3g}, 99% {p99:.3g} ({len(da)} drivable points)")


if __name__ == "__main__":
    main()
