"""Plans in the convnav-plan/1 format (../shared/PLAN_FORMAT.md), read and written exactly.

A plan is a start point and K >= 1 segments; during segment k every robot moves by the
power controller (6) with (theta_k, p_k, alpha_k) for duration_k seconds. Units: positions
in plan units, theta in radians relative to the gradient, duration in seconds.

Constructing a Plan validates every rule of the format and names the offending field; the
only defaults are the two the format states (``goal_half_width`` = 0.05 and
``uncertainty_radius`` = ``goal_half_width``). Reading and writing files is
``convnav.planfile``; waypoints -> segments is ``convnav.waypoints``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.errors import HillError, PlanFormatError
from convnav.hill import Hill, hill_from_spec

FORMAT = "convnav-plan/1"
DEFAULT_GOAL_HALF_WIDTH = 0.05
MAX_SEGMENTS = 100_000
SEGMENT_FIELDS = ("theta", "p", "alpha", "duration")
TOP_FIELDS = (
    "format", "hill", "start", "goal", "goal_half_width", "uncertainty_radius",
    "segments", "waypoints", "method", "meta",
)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Segments:
    """The K segments of a plan, each array shape (K,)."""

    theta: FloatArray
    p: FloatArray
    alpha: FloatArray
    duration: FloatArray

    def __post_init__(self) -> None:
        arrays = {}
        for name in SEGMENT_FIELDS:
            a = np.array(getattr(self, name), dtype=float).reshape(-1)
            a.setflags(write=False)
            arrays[name] = a
            object.__setattr__(self, name, a)
        k = arrays["theta"].size
        for name, a in arrays.items():
            if a.size != k:
                raise PlanFormatError(
                    f"`segments.{name}` has length {a.size}, but `segments.theta` has {k}"
                )
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise PlanFormatError(
                    f"`segments.{name}[{bad[0]}]` must be finite, got {a[bad[0]]!r}"
                )
        if k < 1:
            raise PlanFormatError("`segments` must hold at least one segment (K >= 1)")
        if k > MAX_SEGMENTS:
            raise PlanFormatError(f"`segments` holds {k} segments, more than the {MAX_SEGMENTS} "
                                  "convnav reads (real plans have tens to thousands)")
        bad = np.flatnonzero(arrays["duration"] <= 0.0)
        if bad.size:
            raise PlanFormatError(
                f"`segments.duration[{bad[0]}]` must be > 0, got {arrays['duration'][bad[0]]!r}"
            )
        bad = np.flatnonzero(arrays["alpha"] < 0.0)
        if bad.size:
            raise PlanFormatError(
                f"`segments.alpha[{bad[0]}]` must be >= 0, got {arrays['alpha'][bad[0]]!r}"
            )

    def __len__(self) -> int:
        return int(self.theta.size)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Segments):
            return NotImplemented
        return all(np.array_equal(getattr(self, n), getattr(other, n)) for n in SEGMENT_FIELDS)

    @property
    def times(self) -> FloatArray:
        """Segment boundary times, shape (K + 1,), starting at 0 [s]."""
        return np.concatenate([[0.0], np.cumsum(self.duration)])


def parse_point(name: str, value: Any) -> tuple[float, float]:
    """``value`` as a finite point (x, y), or PlanFormatError naming ``name``."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if (
        not isinstance(value, list | tuple)
        or len(value) != 2
        or not all(is_number(v) for v in value)
    ):
        raise PlanFormatError(f"`{name}` must be a point [x, y] of two numbers, got {value!r}")
    x, y = float(value[0]), float(value[1])
    if not (math.isfinite(x) and math.isfinite(y)):
        raise PlanFormatError(f"`{name}` must be finite, got {value!r}")
    return (x, y)


def is_number(v: Any) -> bool:
    """True for a real number that is not a bool (JSON numbers as Python reads them)."""
    return isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool)


def _positive(name: str, value: Any) -> float:
    if not is_number(value) or not math.isfinite(float(value)) or float(value) <= 0.0:
        raise PlanFormatError(f"`{name}` must be a finite number > 0, got {value!r}")
    return float(value)


@dataclass(frozen=True, eq=False)
class Plan:
    """One convnav-plan/1 plan. Construct directly or with ``convnav.planfile.read_plan``.

    ``uncertainty_radius`` None means "equal to goal_half_width" and is written out
    explicitly. ``waypoints`` (K + 1, 2) is the planner's intended path, or None.
    ``base_dir`` (not written) is where a relative grid-hill path is resolved.
    """

    hill: Mapping[str, Any]
    start: tuple[float, float]
    goal: tuple[float, float]
    segments: Segments
    goal_half_width: float = DEFAULT_GOAL_HALF_WIDTH
    uncertainty_radius: float | None = None
    waypoints: FloatArray | None = None
    method: str | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)
    base_dir: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.hill, Mapping) or not isinstance(self.hill.get("kind"), str):
            raise PlanFormatError(f"`hill` must be an object with a `kind`, got {self.hill!r}")
        object.__setattr__(self, "hill", dict(self.hill))
        object.__setattr__(self, "start", parse_point("start", self.start))
        object.__setattr__(self, "goal", parse_point("goal", self.goal))
        if not isinstance(self.segments, Segments):
            raise PlanFormatError("`segments` must be a Segments object")
        eta = _positive("goal_half_width", self.goal_half_width)
        object.__setattr__(self, "goal_half_width", eta)
        r = self.uncertainty_radius
        object.__setattr__(
            self, "uncertainty_radius", eta if r is None else _positive("uncertainty_radius", r)
        )
        if self.waypoints is not None:
            try:
                w = np.array(self.waypoints, dtype=float)
            except (TypeError, ValueError):
                raise PlanFormatError("`waypoints` must be a list of [x, y] points") from None
            k = len(self.segments)
            if w.ndim != 2 or w.shape[1] != 2:
                raise PlanFormatError(f"`waypoints` must be a list of [x, y] points, got {w.shape}")
            if w.shape[0] != k + 1:
                raise PlanFormatError(
                    f"`waypoints` must hold K + 1 = {k + 1} points, got {w.shape[0]}"
                )
            bad = np.flatnonzero(~np.all(np.isfinite(w), axis=1))
            if bad.size:
                raise PlanFormatError(f"`waypoints[{bad[0]}]` must be finite")
            scale = 1.0 + max(abs(self.start[0]), abs(self.start[1]))
            if np.max(np.abs(w[0] - np.asarray(self.start))) > 1e-9 * scale:
                raise PlanFormatError(
                    f"`waypoints[0]` must equal `start` {list(self.start)}, got {w[0].tolist()}"
                )
            w.setflags(write=False)
            object.__setattr__(self, "waypoints", w)
        if self.method is not None and not isinstance(self.method, str):
            raise PlanFormatError(f"`method` must be a string, got {self.method!r}")
        if not isinstance(self.meta, Mapping):
            raise PlanFormatError(f"`meta` must be an object, got {self.meta!r}")
        object.__setattr__(self, "meta", dict(self.meta))

    @property
    def radius(self) -> float:
        """r, the uncertainty circle's radius (resolved, never None)."""
        assert self.uncertainty_radius is not None
        return self.uncertainty_radius

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Plan):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def build_hill(self) -> Hill:
        """The hill this plan runs on; checks that start and goal lie on its domain."""
        try:
            hill = hill_from_spec(dict(self.hill), self.base_dir)
        except HillError as exc:
            raise PlanFormatError(str(exc)) from None
        for name in ("start", "goal"):
            pt = getattr(self, name)
            if not hill.domain.contains(pt):
                d = hill.domain
                raise PlanFormatError(
                    f"`{name}` {list(pt)} lies outside the hill's domain "
                    f"[{d.x_min}, {d.x_max}] x [{d.y_min}, {d.y_max}]"
                )
        return hill

    def goal_reached(self, q: ArrayLike) -> NDArray[np.bool_]:
        """True where q (..., 2) lies in the goal square |x - gx| <= eta, |y - gy| <= eta."""
        a = np.asarray(q, dtype=float)
        d = np.abs(a - np.asarray(self.goal))
        return np.asarray(np.all(d <= self.goal_half_width, axis=-1))

    def to_dict(self) -> dict[str, Any]:
        """The plan as a JSON-ready object, all fields explicit."""
        out: dict[str, Any] = {
            "format": FORMAT,
            "hill": dict(self.hill),
            "start": list(self.start),
            "goal": list(self.goal),
            "goal_half_width": self.goal_half_width,
            "uncertainty_radius": self.uncertainty_radius,
            "segments": {n: getattr(self.segments, n).tolist() for n in SEGMENT_FIELDS},
        }
        if self.waypoints is not None:
            out["waypoints"] = self.waypoints.tolist()
        if self.method is not None:
            out["method"] = self.method
        out["meta"] = _jsonable(self.meta)
        return out


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj
