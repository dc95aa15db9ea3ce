"""Re-aiming a plan's segments at its waypoints with an accurate integrator: T-OPT's after
each solve on rough ground (``convnav.topt.rough``), and a B-RRT path's whose executed robot
leaves the tree's nodes (``convnav.planners.executed``).

T-OPT ties consecutive waypoints by a few RK4 steps of each segment's controller. On rough
terrain (a DEM's valleys, near flat ground) that shooting is accurate to centimetres per
segment, and a divergent plan (m1's p = 1 above all) amplifies those errors a thousandfold:
the executed robot, which starts exactly at the start, then misses the goal although the
optimized path reaches it. Measured on the Jacksboro DEM (50 pairs, m1): the executed end
was 0.1 m to 1.2 km from the last waypoint.

The fix keeps the optimized path and corrects the controls: segment by segment, from where
the executed robot really is, Newton's method on the segment's heading theta and gain
log alpha (p and the duration stay) puts the accurate flow's end (Dormand-Prince, rtol
RTOL) on the next waypoint. The executed robot then passes through every waypoint, so
nothing accumulates. The corrections are as small as the shooting's errors (their largest
is reported); a segment whose end cannot be reached within NEWTON_STEPS keeps its best
controls and the report says how far it ends (inf: its integration failed, and the
segments after it are left as they were).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from convnav.controller import power_field
from convnav.hill import Hill
from convnav.plan import Segments

FloatArray = NDArray[np.float64]
RTOL = 1e-10
NEWTON_STEPS = 8
PROBE = 1e-6  # finite-difference step in theta [rad] and log alpha
MAX_CHANGE = 0.2  # the largest Newton step in theta [rad] and in log alpha
MISS_TOLERANCE = 1e-6  # relative to the largest coordinate, for ``reached``
# A segment whose end Newton cannot put on its waypoint (its target lies near a separatrix
# of the flow) may still be followed: the next segment is aimed from where it really ends.
# ``followed`` allows ends within this fraction of the segment's own step (waypoint to
# waypoint); measured on Jacksboro m8 pair 3, segment 9: 1.8% at 4 RK4 substeps.
FOLLOW_FRACTION = 0.05
FLAT_SAMPLES = 65  # points per segment at which the executed path's slope is checked
# T-OPT asks the executed path to keep this multiple of the flat threshold (the NLP keeps
# PLANNING_FACTOR = 3 at its substeps), a margin for the simulator's own integration error:
# a dip below it calls for finer shooting. Measured on Jacksboro: m8 pair 0 dipped to 0.997x
# between 33 samples that all passed 1x (its simulated robot stopped there); m1's plans on
# pairs 0-7 dip to 1.17-3.0x (2x failed three of them).
EXECUTION_FACTOR = 1.1
MAX_EVALUATIONS = 5000  # field evaluations per integration (a segment is ~50 RK steps)


class _Spent(Exception):
    """An integration ran out of its evaluation budget (stiff or flat ground) or left the
    finite numbers."""


@dataclass(frozen=True)
class Reshoot:
    """The corrected segments and what the correction did: the largest change of heading
    [rad] and of log gain, and the largest distance [plan units] between a segment's
    executed end and its waypoint after the correction (``before``: without it);
    ``reached``: every segment ends within MISS_TOLERANCE of the map's size of its
    waypoint; ``max_relative_miss``: the largest miss over its segment's step;
    ``starts``: the executed segment starts (N - 1, 2); ``failed_at``: the segment whose
    executed path fails (its integration, or flat ground) or where the deadline stopped
    the correction (``out_of_time``), None when none does."""

    segments: Segments
    max_heading_change: float
    max_log_gain_change: float
    max_miss: float
    max_miss_before: float
    reached: bool
    failed_at: int | None = None
    out_of_time: bool = False
    max_relative_miss: float = 0.0
    starts: FloatArray | None = field(default=None, compare=False, repr=False)

    @property
    def followed(self) -> bool:
        """Every segment ran and ends on its waypoint, or within FOLLOW_FRACTION of its
        step of it (the next one aimed from there)."""
        return self.failed_at is None and (self.reached
                                           or self.max_relative_miss <= FOLLOW_FRACTION)

    def summary(self) -> dict[str, float | bool | int | None]:
        """A JSON-ready digest for the plan's solve metadata."""
        return {"max_heading_change_deg": math.degrees(self.max_heading_change),
                "max_log_gain_change": self.max_log_gain_change,
                "max_miss": self.max_miss, "max_miss_before": self.max_miss_before,
                "reached": self.reached, "failed_at": self.failed_at,
                "out_of_time": self.out_of_time, "max_relative_miss": self.max_relative_miss,
                "followed": self.followed}


def _ends(hill: Hill, z: FloatArray, theta: FloatArray, p: float, alpha: FloatArray,
          duration: float, scale: float) -> FloatArray:
    """The accurate flow's ends (n, 2) from z under n controls (theta, alpha) at once."""
    return _flow(hill, z, theta, p, alpha, duration, scale)[-1]


def _flow(hill: Hill, z: FloatArray, theta: FloatArray, p: float, alpha: FloatArray,
          duration: float, scale: float, samples: int | None = None) -> FloatArray:
    """The accurate flow (T, n, 2) from z under n controls, at ``samples`` equal times
    (its end last) or at its end alone (all NaN when the integration fails or runs out of
    its budget)."""
    n = theta.size
    count = [0]

    def rhs(_t: float, y: FloatArray) -> FloatArray:
        count[0] += 1
        if count[0] > MAX_EVALUATIONS or not np.all(np.isfinite(y)):
            raise _Spent
        q = y.reshape(n, 2)
        return power_field(hill, q, theta, np.full(n, p), alpha).reshape(-1)

    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            sol = solve_ivp(rhs, (0.0, duration), np.tile(z, n), method="DOP853", rtol=RTOL,
                            atol=RTOL * scale, t_eval=None if samples is None
                            else np.linspace(0.0, duration, samples))
    except _Spent:
        return np.full((1, n, 2), np.nan)
    if sol.status != 0:
        return np.full((1, n, 2), np.nan)
    y = sol.y if samples is not None else sol.y[:, -1:]
    return np.asarray(y.T, dtype=float).reshape(-1, n, 2)


def _aim(hill: Hill, z: FloatArray, target: FloatArray, th: float, lg: float, p: float,
         dur: float, scale: float, tol: float) -> tuple[float, float, float, float]:
    """Newton's method on (theta, log alpha) from z towards ``target``: (the smallest miss,
    its theta, its log alpha, the miss at the first controls)."""
    best = (math.inf, th, lg)
    first = math.inf
    delta = np.zeros(2)
    for step in range(NEWTON_STEPS + 1):
        ends = _ends(hill, z, np.array([th, th + PROBE, th]), p,
                     np.exp([lg, lg, lg + PROBE]), dur, scale)
        r = ends[0] - target
        err = float(np.linalg.norm(r))
        if step == 0:
            first = err
        if not err < best[0]:
            # worse, or the integration failed: halve the step from the best controls
            # (near a separatrix of the flow the end is steep in theta: measured on
            # Jacksboro m8 pair 3, 1.7e-3 at theta and 2.3e-2 at theta + 1e-3)
            if not math.isfinite(best[0]):
                break
            delta *= 0.5
            th, lg = best[1] + float(delta[0]), best[2] + float(delta[1])
            continue
        best = (err, th, lg)
        if err <= tol or step == NEWTON_STEPS:
            break
        jac = np.column_stack([ends[1] - ends[0], ends[2] - ends[0]]) / PROBE
        try:
            delta = np.linalg.solve(jac, -r)
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(delta)):
            break
        delta *= min(1.0, MAX_CHANGE / max(float(np.max(np.abs(delta))), 1e-300))
        th, lg = th + float(delta[0]), lg + float(delta[1])
    return best[0], best[1], best[2], first


# What a caller may ask of a re-aimed segment: given (start, theta, p, alpha), a power to
# aim with instead (its constraint fails at p), or None (it holds).
PowerRepair = Callable[[FloatArray, float, float, float], float | None]
REPAIR_ROUNDS = 2  # re-aimings with a repaired power per segment


def reshoot(hill: Hill, segments: Segments, waypoints: FloatArray,
            floor: float = 0.0, left: Callable[[], float] | None = None,
            repair: PowerRepair | None = None) -> Reshoot:
    """Segments whose accurate execution from ``waypoints[0]`` passes through every
    waypoint (module docstring). ``waypoints`` (N, 2), N - 1 = the number of segments.
    ``floor``: the smallest |grad h| the executed path may reach (at the integrator's
    steps); a segment that goes below it stops the correction there (``failed_at``).
    ``left``: seconds left of the caller's deadline; once none are, the correction stops
    before the next segment (``failed_at``, ``out_of_time``). ``repair``: where a re-aimed
    segment breaks the caller's constraint at its start, the power to aim it with instead
    (up to REPAIR_ROUNDS times; the segment keeps the last)."""
    pts = np.asarray(waypoints, dtype=float)
    theta = np.array(segments.theta, dtype=float)
    alpha = np.array(segments.alpha, dtype=float)
    powers = np.array(segments.p, dtype=float)
    scale = float(np.max(np.abs(pts))) + 1.0
    z = pts[0].copy()
    d_theta = d_gain = miss = miss_before = relative = 0.0
    starts = np.full((theta.size, 2), np.nan)
    flat_at: int | None = None
    late = False
    for k in range(theta.size):
        if left is not None and left() <= 0.0:
            miss, flat_at, late = math.inf, k, True
            break
        p, dur, target = float(powers[k]), float(segments.duration[k]), pts[k + 1]
        starts[k] = z
        tol = 1e-8 * (float(np.linalg.norm(target - pts[k])) + 1e-12 * scale)
        err, th, lg, first = _aim(hill, z, target, theta[k], math.log(alpha[k]), p, dur,
                                  scale, tol)
        miss_before = max(miss_before, first)
        for _ in range(REPAIR_ROUNDS if repair is not None else 0):
            assert repair is not None
            better = repair(z, th, p, math.exp(lg)) if math.isfinite(err) else None
            if better is None:
                break
            again = _aim(hill, z, target, th, lg, better, dur, scale, tol)
            if not math.isfinite(again[0]):
                break
            p, (err, th, lg) = better, again[:3]
        powers[k] = p
        d_theta = max(d_theta, abs(th - theta[k]))
        d_gain = max(d_gain, abs(lg - math.log(alpha[k])))
        theta[k], alpha[k] = th, math.exp(lg)
        path = _flow(hill, z, np.array([th]), p, np.array([alpha[k]]), dur, scale,
                     samples=FLAT_SAMPLES)[:, 0]
        z = path[-1]
        miss_k = float(np.linalg.norm(z - target))
        miss = max(miss, miss_k)
        relative = max(relative, miss_k / max(float(np.linalg.norm(target - pts[k])), 1e-300))
        finite = bool(np.all(np.isfinite(path)))
        if not (finite and np.min(np.linalg.norm(hill.gradient(path), axis=-1)) >= floor):
            # the rest keep their controls; the report says where and why
            miss, flat_at = math.inf, k
            break
    out = Segments(theta=theta, p=powers, alpha=alpha,
                   duration=np.asarray(segments.duration, dtype=float))
    return Reshoot(out, d_theta, d_gain, miss, miss_before, miss <= MISS_TOLERANCE * scale,
                   flat_at, late, relative if math.isfinite(miss) else math.inf, starts)
