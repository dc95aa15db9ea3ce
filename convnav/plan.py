"""Plans in the convnav-plan/1 format (../shared/PLAN_FORMAT.md), read and written exactly.

A plan is a start point and K >= 1 segments; during segment k every robot moves by the
power controller (6) with (theta_k, p_k, alpha_k) for duration_k seconds. Units: positions
in plan units, theta in radians relative to the gradient, duration in seconds.

Reading validates every rule of the format and names the offending field; nothing missing
is guessed (the only defaults are the two the format states: ``goal_half_width`` = 0.05 and
``uncertainty_radius`` = ``goal_half_width``). Unknown fields are refused, so a misspelled
optional field cannot silently fall back to its default. NaN and infinity are refused,
whether as JSON extensions or as values.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.controller import action_from_velocity
from convnav.errors import HillError, PlanFormatError
from convnav.hill import Hill, hill_from_spec

FORMAT = "convnav-plan/1"
DEFAULT_GOAL_HALF_WIDTH = 0.05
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


def _point(name: str, value: Any) -> tuple[float, float]:
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if (
        not isinstance(value, list | tuple)
        or len(value) != 2
        or not all(_is_number(v) for v in value)
    ):
        raise PlanFormatError(f"`{name}` must be a point [x, y] of two numbers, got {value!r}")
    x, y = float(value[0]), float(value[1])
    if not (math.isfinite(x) and math.isfinite(y)):
        raise PlanFormatError(f"`{name}` must be finite, got {value!r}")
    return (x, y)


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool)


def _positive(name: str, value: Any) -> float:
    if not _is_number(value) or not math.isfinite(float(value)) or float(value) <= 0.0:
        raise PlanFormatError(f"`{name}` must be a finite number > 0, got {value!r}")
    return float(value)


@dataclass(frozen=True, eq=False)
class Plan:
    """One convnav-plan/1 plan. Construct directly or with :func:`read_plan`.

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
        object.__setattr__(self, "start", _point("start", self.start))
        object.__setattr__(self, "goal", _point("goal", self.goal))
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


def plan_from_dict(obj: Any, base_dir: str | None = None) -> Plan:
    """Validate a parsed JSON object against convnav-plan/1 and build the Plan."""
    if not isinstance(obj, dict):
        raise PlanFormatError(f"a plan must be a JSON object, got {type(obj).__name__}")
    unknown = sorted(set(obj) - set(TOP_FIELDS))
    if unknown:
        raise PlanFormatError(f"`{unknown[0]}` is not a convnav-plan/1 field")
    for name in ("format", "hill", "start", "goal", "segments"):
        if name not in obj:
            raise PlanFormatError(f"`{name}` is required but missing")
    if obj["format"] != FORMAT:
        raise PlanFormatError(f"`format` must be exactly {FORMAT!r}, got {obj['format']!r}")
    hill = obj["hill"]
    if not isinstance(hill, dict) or "kind" not in hill:
        raise PlanFormatError(f"`hill` must be an object with a `kind`, got {hill!r}")
    if not isinstance(hill["kind"], str):
        raise PlanFormatError(f"`hill.kind` must be a string, got {hill['kind']!r}")
    seg = obj["segments"]
    if not isinstance(seg, dict):
        raise PlanFormatError(f"`segments` must be an object, got {type(seg).__name__}")
    unknown = sorted(set(seg) - set(SEGMENT_FIELDS))
    if unknown:
        raise PlanFormatError(f"`segments.{unknown[0]}` is not a segment field")
    arrays = {}
    for name in SEGMENT_FIELDS:
        if name not in seg:
            raise PlanFormatError(f"`segments.{name}` is required but missing")
        a = seg[name]
        if not isinstance(a, list):
            raise PlanFormatError(f"`segments.{name}` must be an array, got {type(a).__name__}")
        for i, v in enumerate(a):
            if not _is_number(v):
                raise PlanFormatError(f"`segments.{name}[{i}]` must be a number, got {v!r}")
        arrays[name] = a
    if len(arrays["theta"]) == 0:
        raise PlanFormatError("`segments` must hold at least one segment (K >= 1)")
    waypoints = obj.get("waypoints")
    if waypoints is not None:
        if not isinstance(waypoints, list):
            raise PlanFormatError("`waypoints` must be a list of [x, y] points")
        for i, pt in enumerate(waypoints):
            _point(f"waypoints[{i}]", pt)
    if "meta" in obj and not isinstance(obj["meta"], dict):
        raise PlanFormatError(f"`meta` must be an object, got {type(obj['meta']).__name__}")
    if "method" in obj and not isinstance(obj["method"], str):
        raise PlanFormatError(f"`method` must be a string, got {obj['method']!r}")
    if "uncertainty_radius" in obj and obj["uncertainty_radius"] is None:
        raise PlanFormatError("`uncertainty_radius` must be a finite number > 0, got None")
    return Plan(
        hill=hill,
        start=obj["start"],
        goal=obj["goal"],
        segments=Segments(**{k: np.asarray(v, dtype=float) for k, v in arrays.items()}),
        goal_half_width=obj.get("goal_half_width", DEFAULT_GOAL_HALF_WIDTH),
        uncertainty_radius=obj.get("uncertainty_radius"),
        waypoints=None if waypoints is None else np.asarray(waypoints, dtype=float),
        method=obj.get("method"),
        meta=obj.get("meta", {}),
        base_dir=base_dir,
    )


def _no_constants(name: str) -> Any:
    raise PlanFormatError(f"plan JSON contains {name}, which is not a finite number")


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise PlanFormatError(f"`{k}` appears twice in one object")
        out[k] = v
    return out


def parse_plan(text: str, base_dir: str | None = None) -> Plan:
    """Parse and validate a convnav-plan/1 document from a string."""
    try:
        obj = json.loads(text, parse_constant=_no_constants, object_pairs_hook=_no_duplicates)
    except json.JSONDecodeError as exc:
        raise PlanFormatError(f"not valid JSON: {exc.msg} at line {exc.lineno}") from None
    return plan_from_dict(obj, base_dir)


def read_plan(path: str | Path) -> Plan:
    """Read and validate a plan file. Raises PlanFormatError naming the field or the file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PlanFormatError(f"plan file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanFormatError(f"cannot read plan file {p}: {exc}") from None
    return parse_plan(text, str(p.resolve().parent))


def plan_to_json(plan: Plan) -> str:
    """The plan file's text, exactly as write_plan writes it."""
    return json.dumps(plan.to_dict(), indent=1, allow_nan=False) + "\n"


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 text atomically: a temporary file in the same folder, flushed to disk,
    then renamed into place. A crash leaves the old file or the new one, never half."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


def write_plan(plan: Plan, path: str | Path) -> Path:
    """Write the plan as UTF-8 JSON, atomically (a temporary file renamed into place)."""
    return atomic_write_text(path, plan_to_json(plan))


def segments_from_waypoints(
    hill: Hill, positions: ArrayLike, velocities: ArrayLike, powers: ArrayLike, dt: float
) -> Segments:
    """Segments from T-OPT-style waypoints (x, y, vx, vy, p) and a time step dt [s].

    ``positions``, ``velocities`` (N, 2) and ``powers`` (N,): segment k (k < N - 1) uses
    waypoint k's velocity and power, converted at q_k as PLAN_FORMAT.md states. The last
    waypoint's velocity does not move the robot and is not used.
    """
    q = np.asarray(positions, dtype=float)
    v = np.asarray(velocities, dtype=float)
    pw = np.asarray(powers, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2 or q.shape[0] < 2:
        raise PlanFormatError(f"waypoint positions must have shape (N >= 2, 2), got {q.shape}")
    if v.shape != q.shape or pw.shape != q.shape[:1]:
        raise PlanFormatError(
            f"waypoint shapes disagree: positions {q.shape}, velocities {v.shape}, "
            f"powers {pw.shape}"
        )
    if not (math.isfinite(dt) and dt > 0.0):
        raise PlanFormatError(f"`dt` must be a finite number > 0, got {dt!r}")
    theta, alpha = action_from_velocity(hill, q[:-1], v[:-1], pw[:-1])
    return Segments(theta=theta, p=pw[:-1], alpha=alpha, duration=np.full(q.shape[0] - 1, dt))
