"""T-OPT's problem definition (paper sec. 2.4): options, presets and the initial guess.

Decision variables per waypoint i = 0 .. N-1: position q_i = (x_i, y_i), velocity
v_i = (vx_i, vy_i) [plan units / s] and power p_i. Segment i (i < N - 1) runs the power
controller from q_i with the (theta_i, alpha_i) that make its velocity v_i at q_i.

Cost (18)-(19), averaged over the N - 1 segments:

    J = 1/(N-1) sum_i [ sigma D_a(z_i) + nu max(D_m(z_i), -epsilon)
                        + gamma |v_{i+1} - v_i|^2 + rho |v_i|^2 ].

max(D_m, -epsilon) is an epigraph slack s_i >= D_m(z_i), s_i >= -epsilon, written without
square roots as s_i I - F_i positive semidefinite (2 s_i >= a_i + b_i and
(s_i - a_i)(s_i - b_i) >= c_i^2), so the solver sees smooth polynomial constraints.

Bounds (21): q_0 = start; q_{N-1} inside the goal square shrunk by ``goal_tolerance`` (so
the executed robot, which ends within ~1e-6 of q_{N-1}, is inside the true square); every
q_i inside the map; p in [p_min, p_max] or fixed.

Constraint modes at every segment start i < N - 1: none; D_m <= -margin (22), written as
F_i + margin I negative semidefinite; D_a <= -margin (23). ``margin`` turns the strict
inequalities into closed ones. With ``contraction="path"`` (the default) the D_m mode also
holds inside every segment, under the segment's own controller, at its RK4 substep states
and its end; ``"waypoints"`` is the paper's reading (segment starts only), under which a
plan may cross a zero-curvature curve between waypoints (``convnav.contraction``).

Transcription: ``exact`` (default) makes q_{i+1} the controller's flow from q_i over dt,
integrated by ``rk4_substeps`` classical RK4 steps, so the optimized path is the path the
robot executes; ``euler`` is the paper's (20), q_{i+1} = q_i + v_i dt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.cellpath import cell_map_path, resample_polyline, traversable_path
from convnav.contraction import ContractionCheck, CurvatureCells
from convnav.controller import clip_power, power_bounds, power_field
from convnav.discretization import Discretization
from convnav.divergence import strict_contraction_possible
from convnav.errors import InvalidParameterError, check_choice, check_integer, check_number
from convnav.hill import Hill
from convnav.plan import Plan
from convnav.planning import PlanningProblem
from convnav.waypoints import straight_line_waypoints


class Mode(StrEnum):
    """Nonlinear constraint mode (sec. 2.4)."""

    NONE = "none"
    DM = "dm"
    DA = "da"


class Transcription(StrEnum):
    """How consecutive waypoints are tied together."""

    EXACT = "exact"
    EULER = "euler"


class Objective(StrEnum):
    """``convergent``: cost (18)-(19). ``shortest``: the path term alone (method 1).
    ``endpoint``: the divergence terms of (19) replaced by the linearized end spread itself,
    w_max log sigma_max(Phi) + w_det log det(Phi), Phi the plan's state transition matrix
    (``convnav.topt.nlp``); the path and acceleration terms are the paper's."""

    CONVERGENT = "convergent"
    SHORTEST = "shortest"
    ENDPOINT = "endpoint"


# The end-point objective's weights on log sigma_max(Phi) and log det(Phi) (dimensionless,
# since the logs are). The paper's sigma term is about sigma / (2 T) log det(Phi) on the
# default grid (T = 2450 s): 0.006; the sweep in docs/topt.md chose these.
ENDPOINT_MAX_WEIGHT = 0.02
ENDPOINT_DET_WEIGHT = 0.006


@dataclass(frozen=True)
class Weights:
    """Cost weights of (19), the paper's values by default. A zero switches a term off."""

    sigma: float = 30.0
    nu: float = 2.0
    gamma: float = 1e5
    rho: float = 1e4
    epsilon: float = 1.0
    endpoint_max: float = ENDPOINT_MAX_WEIGHT
    endpoint_det: float = ENDPOINT_DET_WEIGHT

    def __post_init__(self) -> None:
        for name in ("sigma", "nu", "gamma", "rho", "endpoint_max", "endpoint_det"):
            check_number(name, getattr(self, name), low=0.0)
        check_number("epsilon", self.epsilon, low=0.0, strict=True)


DEFAULT_MARGIN = 1e-3
DEFAULT_GOAL_TOLERANCE = 1e-3
DEFAULT_MAX_STEP = 0.25


@dataclass(frozen=True)
class ToptOptions:
    """Everything that defines a T-OPT problem except its start and goal.

    ``p_fixed`` (when not None) fixes every p_i and overrides [p_min, p_max].
    ``margin`` [1/s]: the strict constraints (22)/(23) are enforced as <= -margin.
    ``goal_tolerance`` [plan units]: the last waypoint is kept this far inside the goal
    square (it must be smaller than the problem's goal half width, checked at solve time).
    ``max_step`` [plan units]: bound on each component of a segment's displacement v dt,
    which keeps the RK4 shooting accurate (segments are ~0.05 long at the optimum).
    ``max_iter`` and ``time_limit`` [s] bound the solver. ``min_slope``: the smallest
    |grad h| a waypoint or RK4 substep may reach (None: the hill's planning floor,
    ``convnav.flat.planning_slope``; 0 on the paper hill, which has no flat ground);
    ``max_slope``: the largest (None: the hill's ``max_slope``, a DEM's traversable
    limit; 0 or inf: no bound). ``step_error`` [map units, ``convnav.scale``]: the largest
    RK4 error estimate of a segment of the exact transcription (the root of the sum of its
    steps' squared estimates, ``convnav.symbolic.substeps_with_error``); None: the hill's
    (``convnav.topt.warm.STEP_ERROR`` under a contraction constraint on ground that can
    be flat, where a segment's speed |grad h|^(1-p) can change many-fold between
    substeps; for the path term alone (m1), none at first and STEP_ERROR once refined,
    ``convnav.topt.rough.finer_shooting``; none for m2 and on the paper hill); 0: no
    bound.
    ``stop_when_feasible`` (IPOPT): a solve of the path term alone (objective SHORTEST: the
    feasibility phase, and m1) stops at its first iterate that meets every constraint, the
    plan being that iterate; None: the hill's (on under a contraction constraint on ground
    that can be flat, where the feasibility phase needs only a point to start the cost
    phase from, ``convnav.topt.warm``; off otherwise).
    ``segment_cells``: on a grid hill that can be flat, the most cells of the straight line
    from start to goal per segment before the grid is split into shorter segments of the
    same horizon (None: ``convnav.topt.coarse.SEGMENT_CELLS`` on the default grid, and a
    grid asked for kept as it is; 0: the grid as given).
    """

    mode: Mode = Mode.NONE
    contraction: ContractionCheck = ContractionCheck.PATH
    objective: Objective = Objective.CONVERGENT
    p_min: float = 0.0
    p_max: float = 2.0
    p_fixed: float | None = None
    weights: Weights = field(default_factory=Weights)
    grid: Discretization = field(default_factory=Discretization)
    transcription: Transcription = Transcription.EXACT
    rk4_substeps: int = 2
    margin: float = DEFAULT_MARGIN
    max_step: float = DEFAULT_MAX_STEP
    goal_tolerance: float = DEFAULT_GOAL_TOLERANCE
    max_iter: int = 1000
    time_limit: float = 60.0
    min_slope: float | None = None
    max_slope: float | None = None
    step_error: float | None = None
    stop_when_feasible: bool | None = None
    segment_cells: float | None = None

    def __post_init__(self) -> None:
        for name, enum in (("mode", Mode), ("objective", Objective),
                           ("transcription", Transcription),
                           ("contraction", ContractionCheck)):
            object.__setattr__(self, name, check_choice(name, getattr(self, name), enum))
        power_bounds(self.p_min, self.p_max, self.p_fixed)
        if not isinstance(self.weights, Weights):
            raise InvalidParameterError("`weights` must be a Weights object")
        if not isinstance(self.grid, Discretization):
            raise InvalidParameterError("`grid` must be a Discretization object")
        check_integer("rk4_substeps", self.rk4_substeps, low=1)
        check_number("margin", self.margin)
        if self.margin < 0:
            raise InvalidParameterError(f"`margin` must be >= 0, got {self.margin!r}")
        check_number("max_step", self.max_step)
        if self.max_step <= 0:
            raise InvalidParameterError(f"`max_step` must be > 0, got {self.max_step!r}")
        check_number("goal_tolerance", self.goal_tolerance, low=0.0)
        check_integer("max_iter", self.max_iter, low=1)
        if self.min_slope is not None:
            check_number("min_slope", self.min_slope, low=0.0)
        if self.max_slope is not None and not (self.max_slope == math.inf
                                               or self.max_slope >= 0.0):
            check_number("max_slope", self.max_slope, low=0.0)
        if self.step_error is not None:
            check_number("step_error", self.step_error, low=0.0)
        if self.segment_cells is not None:
            check_number("segment_cells", self.segment_cells, low=0.0)
        if not (self.stop_when_feasible is None or isinstance(self.stop_when_feasible, bool)):
            raise InvalidParameterError("`stop_when_feasible` must be true, false or None, "
                                        f"got {self.stop_when_feasible!r}")
        check_number("time_limit", self.time_limit)
        if self.time_limit <= 0:
            raise InvalidParameterError(f"`time_limit` must be > 0, got {self.time_limit!r}")

    @property
    def p_bounds(self) -> tuple[float, float]:
        """(lower, upper) bounds on every p_i."""
        return power_bounds(self.p_min, self.p_max, self.p_fixed)

    @property
    def shape_key(self) -> tuple[object, ...]:
        """What the compiled NLP depends on; start, goal, bounds and weights are inputs."""
        return (self.grid.n, self.grid.dt, self.mode, self.objective, self.transcription,
                self.rk4_substeps, self.path_wise, self.min_slope, self.max_slope,
                self.step_error)

    @property
    def path_wise(self) -> bool:
        """D_m < 0 is required along the whole executed path (not only at waypoints)."""
        return self.mode is Mode.DM and self.contraction is ContractionCheck.PATH


@dataclass(frozen=True)
class Guess:
    """An initial guess on the waypoint grid: positions, velocities (N, 2), powers (N,)."""

    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    powers: NDArray[np.float64]
    source: str


def straight_line_guess(problem: PlanningProblem, options: ToptOptions) -> Guess:
    """The paper's initial guess: the straight line to the goal centre at constant velocity,
    with p = 1 clipped into the power bounds."""
    pos, vel = straight_line_waypoints(problem.start, problem.goal, options.grid)
    return Guess(pos, vel, np.full(options.grid.n, clip_power(1.0, options.p_bounds)),
                 "straight_line")


def contraction_seeking_powers(hill: Hill, positions: ArrayLike, options: ToptOptions) -> NDArray:
    """p at each point on the side of 1 that (17) needs for D_m < 0: p_min where the
    curvature is positive, p_max where it is negative, 1 (clipped) where it is zero."""
    from convnav.hill import curvature_sign

    lo, hi = options.p_bounds
    sign = curvature_sign(hill, positions)
    return np.where(sign > 0, lo, np.where(sign < 0, hi, clip_power(1.0, options.p_bounds)))


def da_seeking_powers(hill: Hill, guess: Guess, options: ToptOptions) -> NDArray:
    """The guess's powers where they meet D_a <= -margin (23) at their waypoint, else the
    power bound that makes D_a lowest there. At the guess's fixed velocity v, D_a is linear
    in p (W = M(v, g) (I / |g|^2 - p g g^T / |g|^4) H, ``convnav.divergence``), so one of
    the bounds is its minimum; where neither meets (23), only the path can. The last
    waypoint (no segment starts there) keeps its power."""
    from convnav.divergence import divergence_velocity

    q, v = guess.positions[:-1], guess.velocities[:-1]
    speed = np.maximum(np.linalg.norm(v, axis=-1), 1e-300)

    def d_a(p: float | NDArray) -> NDArray:
        return divergence_velocity(hill, q, v, np.broadcast_to(p, speed.shape)).average / speed

    lo, hi = options.p_bounds
    d_lo, d_hi = d_a(lo), d_a(hi)
    powers = np.array(guess.powers, dtype=float)
    keep = d_a(powers[:-1]) <= -options.margin
    powers[:-1] = np.where(keep, powers[:-1], np.where(d_lo <= d_hi, lo, hi))
    return powers


def guess_from_plan(plan: Plan, hill: Hill, options: ToptOptions) -> Guess:
    """An initial guess built from any plan, e.g. an RRT result to post-process.

    If the plan already lives on this grid (N - 1 segments of duration dt), the guess is
    the plan itself: executed segment starts, the controller's velocity there and each
    segment's p. The exact transcription then holds at the guess. Otherwise the executed
    nominal path is resampled at N points equally spaced in time over the grid's horizon
    (by arc length), with Euler velocities (q_{i+1} - q_i) / dt and the p of the segment
    each point falls in.
    """
    from convnav.simulate import simulate

    grid = options.grid
    lo, hi = options.p_bounds
    res = simulate(plan, hill, particles=3, keep_trajectories=True)
    seg = plan.segments
    if len(seg) == grid.segments and np.allclose(seg.duration, grid.dt, rtol=1e-12, atol=0):
        pos = res.boundaries
        vel = np.empty_like(pos)
        vel[:-1] = power_field(hill, pos[:-1], seg.theta, seg.p, seg.alpha)
        vel[-1] = vel[-2]
        powers = np.append(seg.p, seg.p[-1])
        return Guess(pos, vel, np.clip(powers, lo, hi), "plan_exact")
    traj = res.trajectories
    assert traj is not None
    pts = traj.nominal
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    target = np.linspace(0.0, arc[-1], grid.n)
    pos = np.stack([np.interp(target, arc, pts[:, 0]), np.interp(target, arc, pts[:, 1])], -1)
    vel = np.empty_like(pos)
    vel[:-1] = np.diff(pos, axis=0) / grid.dt
    vel[-1] = vel[-2]
    seg_of = np.clip(np.searchsorted(arc, target, side="right") - 1, 0, arc.size - 1)
    powers = seg.p[np.minimum(traj.segment[seg_of], len(seg) - 1)]
    pos[0] = plan.start
    return Guess(pos, vel, np.clip(powers, lo, hi), "plan_resampled")


def cell_map_guess(hill: Hill, problem: PlanningProblem, options: ToptOptions,
                   cells: CurvatureCells) -> Guess | None:
    """m5's initial guess: the contracting path on the curvature-cell map
    (``convnav.cellpath``) resampled to the grid at constant speed, or None when the map
    has none."""
    path = cell_map_path(hill, problem.start, problem.goal, problem.goal_half_width,
                         options.p_bounds, cells=cells)
    if path is None:
        return None
    pos, vel = _constant_speed(path, options)
    return Guess(pos, vel, contraction_seeking_powers(hill, pos, options), "cell_map")


def _constant_speed(path: NDArray[np.float64], options: ToptOptions
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A polyline resampled to the grid's N waypoints by arc length, with Euler velocities
    (q_{i+1} - q_i) / dt (the last repeats the one before)."""
    pos = resample_polyline(path, options.grid.n)
    vel = np.empty_like(pos)
    vel[:-1] = np.diff(pos, axis=0) / options.grid.dt
    vel[-1] = vel[-2]
    return pos, vel


def crosses_bounds(hill: Hill, positions: ArrayLike, options: ToptOptions,
                   samples: int = 400) -> bool:
    """Whether the polyline ``positions`` crosses ground outside T-OPT's slope window
    [min_slope, max_slope] (sampled at ``samples`` points by arc length)."""
    pts = resample_polyline(np.asarray(positions, dtype=float), samples)
    slope = np.linalg.norm(hill.gradient(pts), axis=-1)
    ceiling = options.max_slope or math.inf
    return bool(np.any(slope < (options.min_slope or 0.0)) or np.any(slope > ceiling))


def terrain_guess(hill: Hill, problem: PlanningProblem, options: ToptOptions) -> Guess | None:
    """The shortest path over traversable ground (``convnav.cellpath.traversable_path``)
    resampled to the grid at constant speed, p = 1 clipped; None when there is none."""
    path = traversable_path(hill, problem.start, problem.goal, options.min_slope or 0.0,
                            options.max_slope or math.inf)
    if path is None:
        return None
    pos, vel = _constant_speed(path, options)
    return Guess(pos, vel, np.full(options.grid.n, clip_power(1.0, options.p_bounds)),
                 "traversable_path")


def impossible_start(hill: Hill, q0: NDArray[np.float64], options: ToptOptions) -> str | None:
    """A proof of infeasibility that needs no solve, or None.

    D_m < 0 at the fixed start q_0 needs a p in the power bounds with
    det(H(q_0)) (p - 1) < 0 (Lemma 2, eq. 15); with p = 1 only, Lemma 1 rules it out
    everywhere."""
    if options.mode is not Mode.DM:
        return None
    lo, hi = options.p_bounds
    if lo == hi == 1.0:
        return "D_m < 0 is impossible with p = 1 (Lemma 1)"
    if not (strict_contraction_possible(hill, q0, lo)
            or strict_contraction_possible(hill, q0, hi)):
        return (f"D_m < 0 is impossible at the start for p in [{lo}, {hi}]: "
                "det(H) (p - 1) < 0 fails there (Lemma 2, eq. 15)")
    return None


def options_summary(options: ToptOptions) -> dict[str, Any]:
    """The options as a JSON-ready object."""
    wt = options.weights
    return {
        "mode": options.mode.value, "objective": options.objective.value,
        "p_bounds": list(options.p_bounds), "n": options.grid.n, "dt": options.grid.dt,
        "transcription": options.transcription.value, "rk4_substeps": options.rk4_substeps,
        "margin": options.margin, "goal_tolerance": options.goal_tolerance,
        "step_error": options.step_error, "stop_when_feasible": options.stop_when_feasible,
        "weights": {"sigma": wt.sigma, "nu": wt.nu, "gamma": wt.gamma, "rho": wt.rho,
                    "epsilon": wt.epsilon, "endpoint_max": wt.endpoint_max,
                    "endpoint_det": wt.endpoint_det},
    }
