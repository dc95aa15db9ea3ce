"""The RRT family with the power controller (paper sec. 2.5): KD-RRT, B-RRT, CR-RRT,
B-RRT* and CR-RRT*, in one engine.

Each iteration samples a point (uniform on the map, or the goal centre with probability
``goal_sample_rate``: 0 for the paper's RRTs, 5% for its RRT*s), finds the nearest node
(vectorized over the tree) and draws ``candidates`` actions (theta uniform on the circle, p
uniform in the power bounds). Each is propagated for arc length ``action_size``
(``convnav.planners.propagate``); candidates that leave the map, or break the CR
constraint at the node, are dropped. The kept candidate is the one whose end is nearest the
sample, the distance scaled by exp(bias * D_a) for B-RRT.

Divergence in the bias is taken at unit speed: D_a of the action with alpha = |g|^(p - 1),
in 1 / plan unit. D_a scales with speed, and the time scale of a plan is arbitrary, so this
makes b = 1.5 mean the same thing whatever the segment durations. On a hill rougher or
smoother than the paper's the search applies b times ``convnav.planners.bias.bias_scale``
(the paper hill's curvature rate over the hill's: 1 on the paper hill, about 0.055 on the
Jacksboro DEM), so that b weighs contraction against distance as it does there; plans
record both (``bias``, ``bias_scale``). The sign used by the CR constraints does not
depend on speed. With ``contraction="path"`` (the default) the D_m
constraint holds along each action, not only at its node: at the action's start, RK4
midpoint and end (``convnav.planners.compiled``); ``"waypoints"`` is the paper's reading.
Under the path rule a pair whose goal lies in another curvature cell than the start is
refused at once with a certificate (``convnav.contraction``).

RRT* (B-RRT*, CR-RRT*) extends like KD-RRT by default (``star_extension="nearest"``): the
candidate nearest the sample wins, unbiased (CR-RRT* still drops candidates that break its
constraint, so every edge meets it); the bias of B-RRT* acts in the rewiring. With
``star_extension="biased"`` it extends with B-RRT's biased (and CR-RRT's constrained)
selection instead, the paper's reading, and the extension's own nearest node also competes
in the choice of parent. Before the new node is added, every node within
``rewire_radius`` (the ``rewire_neighbors`` = 8 nearest of them when there are more, which
bounds the work per iteration in dense trees) grows an exact branch to it (``steer``: the
heading and arc length that reach it; the robot can head anywhere), with p from {0, 1, 2}
(within the bounds) chosen per branch to minimize the branch cost: arc length, times
exp(bias * D_a) for B-RRT*; CR-RRT* keeps only branches that meet its constraint. The
branch with the least cost from the start becomes the new node's edge. Then, as in RRT*,
the near nodes that are cheaper to reach through the new node are rewired to it (an exact
branch, same cost and constraint), and their subtrees' costs follow (``rewire=False``
skips this step and keeps the choice of parent only). After the first
node reaches the goal, ``extra_iterations`` (k) more iterations run, and the cheapest goal
node is returned.

Segment durations: an edge of arc length s lasts s * ``seconds_per_unit`` (1000 s per plan
unit by default, the speed of the T-OPT grid: about 0.05 plan units per 50 s step), and its
alpha is whatever makes the controller cover it in that time, so J_accel compares with
T-OPT's. Replaying a found plan with ``convnav.simulate`` ends where the tree says.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.contraction import Certificate, ContractionCheck
from convnav.controller import power_bounds
from convnav.divergence import divergence_heading
from convnav.errors import InvalidParameterError, check_choice, check_integer, check_number
from convnav.hill import Hill
from convnav.plan import Plan
from convnav.planners.tree import Tree

SECONDS_PER_UNIT = 50.0 / 0.05
STAR_POWERS = (0.0, 1.0, 2.0)


class Constraint(StrEnum):
    """Which divergence a CR-RRT edge must keep negative: none, D_m (22) or D_a (23)."""

    NONE = "none"
    DM = "dm"
    DA = "da"


class StarExtension(StrEnum):
    """How RRT* picks the extension's candidate: ``nearest`` (the end nearest the sample,
    unbiased; CR-RRT* still drops the candidates that break its constraint) or ``biased``
    (the same biased, constrained selection as B-RRT / CR-RRT, the paper's reading)."""

    NEAREST = "nearest"
    BIASED = "biased"


@dataclass(frozen=True)
class RrtOptions:
    """Parameters of one RRT-family planner. The defaults are KD-RRT's (no bias, no
    constraint, no rewiring); the paper's methods are in ``convnav.planners.presets``."""

    star: bool = False
    bias: float = 0.0
    constraint: Constraint = Constraint.NONE
    contraction: ContractionCheck = ContractionCheck.PATH
    action_size: float = 0.025
    rewire_radius: float = 0.025
    rewire_neighbors: int = 8
    candidates: int = 16
    p_min: float = 0.0
    p_max: float = 2.0
    p_fixed: float | None = None
    goal_sample_rate: float = 0.0
    extra_iterations: int = 300
    star_extension: StarExtension = StarExtension.NEAREST
    rewire: bool = True
    max_iter: int = 20000
    time_limit: float = 30.0
    seconds_per_unit: float = SECONDS_PER_UNIT

    def __post_init__(self) -> None:
        for name, enum in (("constraint", Constraint), ("contraction", ContractionCheck),
                           ("star_extension", StarExtension)):
            object.__setattr__(self, name, check_choice(name, getattr(self, name), enum))
        if not isinstance(self.rewire, bool):
            raise InvalidParameterError(f"`rewire` must be True or False, got {self.rewire!r}")
        check_number("bias", self.bias)
        check_number("action_size", self.action_size, low=0.0, strict=True)
        check_number("rewire_radius", self.rewire_radius, low=0.0)
        power_bounds(self.p_min, self.p_max, self.p_fixed)
        for name in ("candidates", "rewire_neighbors", "max_iter"):
            check_integer(name, getattr(self, name), low=1)
        check_integer("extra_iterations", self.extra_iterations, low=0)
        check_number("goal_sample_rate", self.goal_sample_rate, low=0.0)
        if self.goal_sample_rate >= 1.0:
            raise InvalidParameterError(
                f"`goal_sample_rate` must be in [0, 1), got {self.goal_sample_rate!r}")
        check_number("time_limit", self.time_limit, low=0.0, strict=True)
        check_number("seconds_per_unit", self.seconds_per_unit, low=0.0, strict=True)

    @property
    def p_bounds(self) -> tuple[float, float]:
        """(lower, upper) bounds on every edge's p."""
        return power_bounds(self.p_min, self.p_max, self.p_fixed)

    @property
    def path_wise(self) -> bool:
        """D_m < 0 is required along every action (not only at the nodes)."""
        return self.constraint is Constraint.DM and self.contraction is ContractionCheck.PATH


@dataclass(frozen=True)
class RrtResult:
    """Outcome of a search. ``plan`` is None when no path was found; the statistics are
    there either way. ``rejected_plan``: a path the tree found whose executed robot failed
    (``convnav.planners.search``), kept as a guess for other planners when no later search
    found one that passes; ``restarts``: the searches run again after such a path;
    ``failed_segment``: the rejected path's segment that its executed robot could not
    follow (re-aimed, or run as it is), None where it is not known."""

    found: bool
    plan: Plan | None
    reason: str
    iterations: int
    tree_size: int
    solve_time_s: float
    best_cost: float
    goal_nodes: int
    first_found_iteration: int | None
    cost_history: list[tuple[int, float]] = field(default_factory=list)
    tree: Tree | None = None
    build_time_s: float = 0.0
    certificate: Certificate | None = None
    rejected_plan: Plan | None = None
    restarts: int = 0
    failed_segment: int | None = None

    def summary(self) -> dict[str, object]:
        """The search statistics as a JSON-ready object."""
        return {"found": self.found, "reason": self.reason, "iterations": self.iterations,
                "tree_size": self.tree_size, "solve_time_s": self.solve_time_s,
                "build_time_s": self.build_time_s,
                "best_cost": self.best_cost if math.isfinite(self.best_cost) else None,
                "goal_nodes": self.goal_nodes,
                "first_found_iteration": self.first_found_iteration,
                "restarts": self.restarts,
                "certificate": (self.certificate.to_json() if self.certificate is not None
                                else None)}


def unit_speed_divergence(
    hill: Hill, q: ArrayLike, theta: ArrayLike, p: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(D_a, D_m) of actions at unit speed, alpha = |g(q)|^(p - 1); 1 / plan unit."""
    g = np.linalg.norm(hill.gradient(q), axis=-1)
    d = divergence_heading(hill, q, theta, p, g ** (np.asarray(p, dtype=float) - 1.0))
    return d.average, d.maximum


def constraint_allows(constraint: Constraint, da: NDArray[np.float64],
                      dm: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Where edges with divergences D_a ``da`` and D_m ``dm`` meet ``constraint``."""
    if constraint is Constraint.DM:
        return np.asarray(dm < 0.0)
    if constraint is Constraint.DA:
        return np.asarray(da < 0.0)
    return np.ones(np.shape(da), dtype=bool)
