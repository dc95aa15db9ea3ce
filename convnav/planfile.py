"""Reading and writing convnav-plan/1 files (../shared/PLAN_FORMAT.md).

Parsing validates every rule of the format and names the offending field; nothing missing
is guessed (the only defaults are the two the format states: ``goal_half_width`` = 0.05 and
``uncertainty_radius`` = ``goal_half_width``). Unknown fields are refused, so a misspelled
optional field cannot silently fall back to its default. NaN and infinity are refused,
whether as JSON extensions or as values. Writing is atomic (``convnav.atomic``).
"""

from __future__ import annotations

import json
import stat
from pathlib import Path
from typing import Any

import numpy as np

from convnav.atomic import atomic_write_text
from convnav.errors import PlanFormatError
from convnav.plan import (
    DEFAULT_GOAL_HALF_WIDTH,
    FORMAT,
    SEGMENT_FIELDS,
    TOP_FIELDS,
    Plan,
    Segments,
    is_number,
    parse_point,
)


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
            if not is_number(v):
                raise PlanFormatError(f"`segments.{name}[{i}]` must be a number, got {v!r}")
        arrays[name] = a
    if len(arrays["theta"]) == 0:
        raise PlanFormatError("`segments` must hold at least one segment (K >= 1)")
    waypoints = obj.get("waypoints")
    if waypoints is not None:
        if not isinstance(waypoints, list):
            raise PlanFormatError("`waypoints` must be a list of [x, y] points")
        for i, pt in enumerate(waypoints):
            parse_point(f"waypoints[{i}]", pt)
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


MAX_FILE_BYTES = 256 * 2**20  # a plan of 100 000 segments is ~10 MB
MAX_INTEGER_DIGITS = 300  # beyond ~308 digits an integer has no float


def _no_constants(name: str) -> Any:
    raise PlanFormatError(f"plan JSON contains {name}, which is not a finite number")


def _integer(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INTEGER_DIGITS:
        raise PlanFormatError(f"plan JSON contains an integer literal of {len(text)} digits, "
                              "beyond any finite number of the format")
    return int(text)


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise PlanFormatError(f"`{k}` appears twice in one object")
        out[k] = v
    return out


def parse_json(text: str, what: str = "plan") -> Any:
    """JSON text as Python objects, with the format's rules on numbers (no NaN, infinity or
    unbounded integers, no repeated keys); PlanFormatError naming ``what`` otherwise."""
    try:
        return json.loads(text, parse_constant=_no_constants, parse_int=_integer,
                          object_pairs_hook=_no_duplicates)
    except json.JSONDecodeError as exc:
        raise PlanFormatError(f"{what}: not valid JSON: {exc.msg} at line {exc.lineno}") \
            from None
    except RecursionError:
        raise PlanFormatError(f"{what}: JSON nested too deeply") from None


def parse_plan(text: str, base_dir: str | None = None) -> Plan:
    """Parse and validate a convnav-plan/1 document from a string."""
    return plan_from_dict(parse_json(text), base_dir)


def read_text_file(path: str | Path, what: str) -> str:
    """The UTF-8 text of a regular file of at most MAX_FILE_BYTES; PlanFormatError naming
    ``what`` and the file otherwise (a FIFO or device is refused, never opened)."""
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise PlanFormatError(f"{what} file not found: {p}") from None
    except OSError as exc:
        raise PlanFormatError(f"cannot read {what} file {p}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise PlanFormatError(f"{what} file {p} is not a regular file")
    if st.st_size > MAX_FILE_BYTES:
        raise PlanFormatError(f"{what} file {p} is {st.st_size} bytes, more than the "
                              f"{MAX_FILE_BYTES} a {what} file may have")
    try:
        return p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanFormatError(f"cannot read {what} file {p}: {exc}") from None


def read_json_file(path: str | Path, what: str) -> Any:
    """A JSON file's content (see ``read_text_file`` and ``parse_json``)."""
    return parse_json(read_text_file(path, what), f"{what} {path}")


def read_plan(path: str | Path) -> Plan:
    """Read and validate a plan file. Raises PlanFormatError naming the field or the file."""
    p = Path(path)
    obj = parse_json(read_text_file(p, "plan"), f"plan {p}")
    return plan_from_dict(obj, str(p.resolve().parent))


def plan_to_json(plan: Plan) -> str:
    """The plan file's text, exactly as write_plan writes it."""
    return json.dumps(plan.to_dict(), indent=1, allow_nan=False) + "\n"


def write_plan(plan: Plan, path: str | Path) -> Path:
    """Write the plan as UTF-8 JSON, atomically (a temporary file renamed into place)."""
    return atomic_write_text(path, plan_to_json(plan))
