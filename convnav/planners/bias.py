"""B-RRT's bias on terrain of any roughness.

B-RRT scores a candidate action by |end - sample| exp(b D_a), D_a taken at unit speed in
1 / map unit (``convnav.planners.rrt``). The paper's b = 1.5 is tuned on its hill, whose
unit-speed D_a is a few tenths (|D_a| median 0.27, 99th percentile 1.8 at random points,
headings and powers). A DEM planned in map units (``convnav.scale``) keeps its slopes but
packs the terrain's features into the paper's map: its Hessian, and with it D_a, is larger
by the ratio of the feature lengths (Jacksboro crop: median 4.4, 99th percentile 37; the
180 m crop: 4.1 and 45; ``benchmarks/rrt_bias.py``). There exp(1.5 D_a) is 10^3 to 10^29
and the distance to the sample no longer counts: every extension takes the most
contracting action, and the tree stays near its start (the 180 m crop, pair 1 of the
experiment's seed 0: after the 30 s budget every node lies within 0.41 map units of the
start, the goal 1.70 away; with the scale applied, found in 4.6 s). B-RRT m3 over that
crop's 50 experiment pairs: 33 found before, 49 after (the 50th has no drivable path:
``convnav.cellpath``).

So the bias is applied as b * ``bias_scale(hill)``: the paper hill's curvature rate over
this hill's, where the curvature rate is the median of ||H||_2 / |grad h| (1 / map unit,
the unit-speed D_a's natural size: D_a = (cos theta tr H - p (R g)^T H g / |g|^2) / (2 |g|))
over a LATTICE x LATTICE lattice of the map, on ground the planners may drive (not flat).
It is exactly 1 on the paper hill, so the paper's methods are unchanged there.
"""

from __future__ import annotations

import json

import numpy as np

from convnav.flat import planning_slope
from convnav.hill import Hill, PaperHill

LATTICE = 96  # nodes per side of the lattice the curvature rate is the median over
_RATES: dict[str, float] = {}


def curvature_rate(hill: Hill) -> float:
    """The median of ||H||_2 / |grad h| over the map's lattice where the ground is not flat
    (|grad h| >= ``planning_slope``, and > 0), in 1 / (the hill's length unit). Cached per
    hill spec in the process."""
    key = json.dumps(hill.spec(), sort_keys=True, default=str)
    if key not in _RATES:
        d = hill.domain
        xs = np.linspace(d.x_min, d.x_max, LATTICE)
        ys = np.linspace(d.y_min, d.y_max, LATTICE)
        q = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
        slope = np.linalg.norm(hill.gradient(q), axis=-1)
        keep = (slope >= planning_slope(hill)) & (slope > 0.0)
        if not keep.any():
            _RATES[key] = float("nan")
        else:
            curvature = np.linalg.norm(hill.hessian(q[keep]), ord=2, axis=(-2, -1))
            _RATES[key] = float(np.median(curvature / slope[keep]))
    return _RATES[key]


def bias_scale(hill: Hill) -> float:
    """The factor B-RRT's bias is multiplied by on ``hill`` (module docstring): 1 on the
    paper hill, and 1 where the hill has no drivable lattice node to measure (the search
    then finds nothing to extend anyway)."""
    rate = curvature_rate(hill)
    if not (np.isfinite(rate) and rate > 0.0):
        return 1.0
    return curvature_rate(PaperHill()) / rate
