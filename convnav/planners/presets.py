"""The paper's RRT-family methods (sec. 3.1) as named option presets.

| preset | paper method | constraint | a | r |
|---|---|---|---|---|
| m3 | B-RRT | none | 0.025 | - |
| m4 | B-RRT* | none | 0.005 | 0.025 |
| m6 | CR-RRT | D_m < 0 | 0.025 | - |
| m7 | CR-RRT* | D_m < 0 | 0.005 | 0.025 |
| m10 | CR-RRT | D_a < 0 | 0.025 | - |
| m11 | CR-RRT* | D_a < 0 | 0.005 | 0.025 |
| m6w, m7w | m6, m7 with the paper's waypoint-only D_m check | D_m < 0 at nodes | | |
| m4b, m7b, m11b | m4, m7, m11 as we read sec. 2.5 | as m4, m7, m11 | 0.005 | 0.025 |

m6 and m7 require D_m < 0 along every action (``contraction="path"``); m6w and m7w are the
paper's reading, D_m < 0 at the tree nodes only, kept for the comparison with its numbers.
m4b, m7b and m11b are one reading of sec. 2.5's B-RRT* and CR-RRT*: they extend with
B-RRT's biased (and CR-RRT's constrained) selection, and their "rewiring step" is the
choice of parent alone (``rewire=False``), with a budget nearer the paper's times: 60 s and
200000 iterations (the paper's mean m4 time is 181 s).

All have p in [0, 2], bias b = 1.5, 16 candidate actions per extension and, for RRT*, the
goal sampled 5% of the time and k = 300 iterations of rewiring after the goal is first
reached. Budgets: 200000 iterations and 30 s (RRT; 60000 for m6, whose D_m < 0 search
rarely succeeds and would otherwise spend its whole budget on most pairs), 60000 iterations
and 10 s (RRT*). With 20000 iterations B-RRT found 87% of 200 pairs; the pairs it missed
needed 27000 to 180000 iterations.
"""

from __future__ import annotations

from dataclasses import replace

from convnav.contraction import ContractionCheck
from convnav.errors import InvalidParameterError
from convnav.planners.rrt import Constraint, RrtOptions, StarExtension

_RRT = RrtOptions(bias=1.5, action_size=0.025, max_iter=200000)
_STAR = RrtOptions(bias=1.5, action_size=0.005, rewire_radius=0.025, star=True,
                   goal_sample_rate=0.05, max_iter=60000, time_limit=10.0)

RRT_PRESETS: dict[str, RrtOptions] = {
    "m3": _RRT,
    "m4": _STAR,
    "m6": replace(_RRT, constraint=Constraint.DM, max_iter=60000),
    "m7": replace(_STAR, constraint=Constraint.DM),
    "m10": replace(_RRT, constraint=Constraint.DA),
    "m11": replace(_STAR, constraint=Constraint.DA),
}
RRT_PRESETS["m6w"] = replace(RRT_PRESETS["m6"], contraction=ContractionCheck.WAYPOINTS)
RRT_PRESETS["m7w"] = replace(RRT_PRESETS["m7"], contraction=ContractionCheck.WAYPOINTS)
RRT_PRESETS.update({m + "b": replace(RRT_PRESETS[m], star_extension=StarExtension.BIASED,
                                     rewire=False, time_limit=60.0, max_iter=200000)
                    for m in ("m4", "m7", "m11")})

RRT_DESCRIPTIONS = {
    "m3": "B-RRT, p in [0, 2]",
    "m4": "B-RRT*, p in [0, 2]",
    "m6": "CR-RRT with D_m < 0",
    "m7": "CR-RRT* with D_m < 0",
    "m10": "CR-RRT with D_a < 0",
    "m11": "CR-RRT* with D_a < 0",
    "m6w": "CR-RRT with D_m < 0 at the nodes only (the paper's check)",
    "m7w": "CR-RRT* with D_m < 0 at the nodes only (the paper's check)",
    "m4b": "B-RRT*, biased extension, choice of parent only (one reading of sec. 2.5)",
    "m7b": "CR-RRT* with D_m < 0, biased extension, parent only (a reading of sec. 2.5)",
    "m11b": "CR-RRT* with D_a < 0, biased extension, parent only (a reading of sec. 2.5)",
}

# The planner names of the CLI, each a base configuration that flags then adjust.
RRT_PLANNERS: dict[str, RrtOptions] = {
    "kd-rrt": RrtOptions(),
    "b-rrt": _RRT,
    "cr-rrt": replace(_RRT, constraint=Constraint.DA),
    "b-rrt-star": _STAR,
    "cr-rrt-star": replace(_STAR, constraint=Constraint.DA),
}


def rrt_preset(name: str) -> RrtOptions:
    """The options of the RRT method ``name`` (m3, m4, m6, m7, m10, m11, m6w, m7w, m4b,
    m7b, m11b)."""
    try:
        return RRT_PRESETS[name]
    except KeyError:
        raise InvalidParameterError(
            f"unknown RRT preset {name!r}; known: {sorted(RRT_PRESETS)}") from None
