"""Does a plan's convergence survive physics? The verdict, judged against the testbed's
measured resolution floor.

The physics swarm cannot resolve a particle cloud smaller than the scatter that the robots
pick up on their own (slope sensing on the heightfield's facets, turning dynamics): below
some log E_a, physics levels off whatever the plan does. That level, the *resolution
floor*, is measured for one configuration of the testbed (terrain scale and cells, robot
model and contacts, time step, control rate, speed, settle time, gains, sensing, robot
count) by ``python -m validation calibrate`` and stored in ``validation/calibration.json``.

With d = physics - kinematic and TOLERANCE = 0.15 (natural-log units), the verdict is:

* ``agrees``: |d log E_a| <= 0.15 and |d log E_m| <= 0.15;
* ``below_resolution``: not ``agrees``, the kinematic log E_a is below the floor, physics
  log E_a lies in [kinematic - 0.15, floor + 0.15] and |d log E_m| <= 0.15: physics
  confirms the convergence down to what it can resolve. A physics cloud much tighter than
  the model's (physics < kinematic - 0.15) is a disagreement, not a confirmation;
* ``disagrees``: anything else, any comparison with a non-finite figure, and any whose
  nominal robot did not follow its plan: a nominal physics end farther from the kinematic
  end than the larger of the goal square's half width and ``FOLLOW_FRACTION`` (2%) of the
  kinematic path length.

A configuration without a calibration gets a floor of None, and then only ``agrees`` or
``disagrees``.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from dataclasses import asdict, dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

from convnav.errors import ConvnavError
from convnav.hill import Hill
from convnav.plan import DEFAULT_GOAL_HALF_WIDTH
from validation.robot import Filter
from validation.scene import MODELS
from validation.swarm import SwarmOptions
from validation.terrain import CONTACT

TOLERANCE = 0.15
FOLLOW_FRACTION = 0.02  # of the kinematic path length: the nominal end's allowed offset
CALIBRATION_FORMAT = "convnav-physics-calibration/1"
DEFAULT_CALIBRATION = Path(__file__).resolve().parent / "calibration.json"


class CalibrationError(ConvnavError):
    """A calibration file that cannot be read or does not follow its format."""


class CalibrationWarning(UserWarning):
    """No calibration file: verdicts are given without a resolution floor."""


class Verdict(StrEnum):
    """The physics verdict on one comparison (see the module docstring)."""

    AGREES = "agrees"
    BELOW_RESOLUTION = "below_resolution"
    DISAGREES = "disagrees"


@dataclass(frozen=True)
class Resolution:
    """The floor a verdict is judged against: log E_a (None: not calibrated), log E_m
    (None: E_m is resolved everywhere measured), where it comes from, and its bootstrap
    confidence interval (``floor_interval``; None for a calibration without one)."""

    log_E_a: float | None
    log_E_m: float | None
    source: str
    interval: tuple[float, float] | None = None

    @property
    def half_width(self) -> float | None:
        """Half the confidence interval's width (None without one)."""
        return None if self.interval is None else 0.5 * (self.interval[1] - self.interval[0])

    def text(self) -> str:
        """The floor as value +- half-width, for a line of output."""
        if self.log_E_a is None:
            return "no resolution floor"
        hw = self.half_width
        return f"floor log E_a {self.log_E_a:+.2f}" + ("" if hw is None else f" ± {hw:.2f}")

    def to_json(self) -> dict[str, Any]:
        """The ``"resolution"`` object of ``python -m validation compare --json``."""
        return {"log_E_a": self.log_E_a, "log_E_m": self.log_E_m, "source": self.source,
                "interval": None if self.interval is None else list(self.interval),
                "half_width": self.half_width}


BOOTSTRAP_RESAMPLES = 4000
BOOTSTRAP_LEVEL = 0.95


def floor_interval(values: Any, quantile: float, *, resamples: int = BOOTSTRAP_RESAMPLES,
                   level: float = BOOTSTRAP_LEVEL, seed: int = 0
                   ) -> tuple[float, float, float]:
    """(floor, low, high): the ``quantile`` of the physics log E_a ``values`` of the
    saturated plans, and its bootstrap percentile interval at ``level`` (the plans
    resampled with replacement ``resamples`` times, from a fixed seed)."""
    import numpy as np

    v = np.asarray(values, dtype=float)
    rng = np.random.default_rng(seed)
    boot = np.quantile(v[rng.integers(0, v.size, (resamples, v.size))], quantile, axis=1)
    tail = 0.5 * (1.0 - level)
    lo, hi = np.quantile(boot, [tail, 1.0 - tail])
    return float(np.quantile(v, quantile)), float(lo), float(hi)


def judge(kin_log_E_a: float, phys_log_E_a: float, kin_log_E_m: float, phys_log_E_m: float,
          floor_log_E_a: float | None, *, followed: bool = True) -> Verdict:
    """The verdict of the rule in the module docstring, applied exactly. ``followed``: the
    nominal physics robot ended near enough the kinematic nominal's end
    (``nominal_followed``)."""
    values = (kin_log_E_a, phys_log_E_a, kin_log_E_m, phys_log_E_m)
    if not followed or not all(math.isfinite(v) for v in values):
        return Verdict.DISAGREES
    d_a, d_m = phys_log_E_a - kin_log_E_a, phys_log_E_m - kin_log_E_m
    if abs(d_a) <= TOLERANCE and abs(d_m) <= TOLERANCE:
        return Verdict.AGREES
    if (floor_log_E_a is not None and kin_log_E_a < floor_log_E_a
            and kin_log_E_a - TOLERANCE <= phys_log_E_a <= floor_log_E_a + TOLERANCE
            and abs(d_m) <= TOLERANCE):
        return Verdict.BELOW_RESOLUTION
    return Verdict.DISAGREES


def nominal_followed(end_difference: float, path_length: float,
                     goal_half_width: float) -> bool:
    """Whether a nominal robot that ended ``end_difference`` from the kinematic nominal's
    end followed a plan of kinematic ``path_length``: within the larger of the goal half
    width and FOLLOW_FRACTION of the path length (all in plan units)."""
    return bool(math.isfinite(end_difference)
                and end_difference <= max(goal_half_width, FOLLOW_FRACTION * path_length))


def _model_digest() -> str:
    h = hashlib.sha256(CONTACT.encode())
    for path in sorted(MODELS.glob("*.xml")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def hill_identity(hill: Hill | None) -> dict[str, Any]:
    """What identifies a hill's terrain, wherever its file lies: the paper hill by name, a
    grid or DEM by the digest of its heights, its map and its spline degree."""
    if hill is None or not getattr(hill, "has_flat_ground", True):
        return {"kind": "paper"}
    from convnav.dem import heights_digest

    heights = getattr(hill, "heights", None)
    d = hill.domain
    out: dict[str, Any] = {"kind": hill.spec().get("kind", "custom"),
                           "map": [d.x_min, d.x_max, d.y_min, d.y_max]}
    if heights is not None:
        out["sha256"] = heights_digest(heights)
        out["degree"] = getattr(hill, "degree", None)
    return out


def configuration(options: SwarmOptions, hill: Hill | None = None,
                  radius: float = DEFAULT_GOAL_HALF_WIDTH) -> dict[str, Any]:
    """What the floor depends on, as a JSON object: the hill (``hill_identity``) and the
    uncertainty radius, terrain scale and cells, the robot model (a digest of models/*.xml
    and the contact parameters), the MuJoCo version, time step, control rate, speed, settle
    time, gains, sensing and robot count. Threads do not enter. ``options`` are resolved
    for the hill first (``SwarmOptions.for_hill``)."""
    import mujoco

    o = options.for_hill(hill) if hill is not None else options
    s = o.terrain
    imperfect = {} if o.imperfections.ideal else {"imperfections": o.imperfections.to_json()}
    return {**imperfect,
        "hill": hill_identity(hill), "radius": float(radius),
        "terrain": {"horizontal_m": s.horizontal_m, "vertical_m": s.vertical_m,
                    "cell_m": s.cell_m},
        "model": _model_digest(), "mujoco": mujoco.__version__,
        "timestep": o.timestep, "control_every": o.control_every,
        "target_speed_mps": o.speed, "settle_s": o.settle_s,
        # the first-order filter (and None, when no hill chose one) is written as no entry:
        # every floor stored before the lag-free filter existed was measured with it
        "gains": {k: (v.value if isinstance(v, StrEnum) else v)
                  for k, v in asdict(o.gains).items()
                  if not (k == "filter" and v in (None, Filter.FIRST_ORDER))},
        "sensing": o.sensing.value, "robots": o.particles,
    }


def _entry_ok(entry: Any) -> bool:
    if not isinstance(entry, dict) or not isinstance(entry.get("configuration"), dict):
        return False
    floor = entry.get("log_E_a")
    em = entry.get("log_E_m")
    iv = entry.get("interval")
    interval_ok = iv is None or (isinstance(iv, list) and len(iv) == 2 and all(
        isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
        for x in iv) and iv[0] <= iv[1])
    return (isinstance(floor, int | float) and not isinstance(floor, bool)
            and math.isfinite(floor)
            and (em is None or (isinstance(em, int | float) and math.isfinite(em)))
            and isinstance(entry.get("source"), str) and interval_ok)


def read_calibrations(path: str | Path) -> list[dict[str, Any]]:
    """The calibrations in a file (a regular file of bounded size, never a FIFO or device),
    checked; CalibrationError names what is wrong."""
    from convnav.errors import PlanFormatError
    from convnav.planfile import read_json_file

    p = Path(path)
    try:
        obj = read_json_file(p, "calibration")
    except PlanFormatError as exc:
        raise CalibrationError(str(exc)) from None
    if not isinstance(obj, dict) or obj.get("format") != CALIBRATION_FORMAT:
        raise CalibrationError(f"calibration {p}: `format` must be {CALIBRATION_FORMAT!r}")
    entries = obj.get("calibrations")
    if not isinstance(entries, list):
        raise CalibrationError(f"calibration {p}: `calibrations` must be a list")
    for i, entry in enumerate(entries):
        if not _entry_ok(entry):
            raise CalibrationError(
                f"calibration {p}: `calibrations[{i}]` needs a `configuration` object, a "
                "finite `log_E_a`, `log_E_m` (finite or null), a `source` string and an "
                "`interval` [low, high] or none")
    return entries


def resolution_for(options: SwarmOptions, path: str | Path | None = None,
                   hill: Hill | None = None,
                   radius: float = DEFAULT_GOAL_HALF_WIDTH) -> Resolution:
    """The floor for this configuration (``configuration``: options, hill and radius) from
    the calibration file (the package's own by default). A missing file gives a null floor
    and a CalibrationWarning; a corrupt one raises CalibrationError; a file without this
    configuration gives a null floor, and the source says so."""
    p = Path(path) if path is not None else DEFAULT_CALIBRATION
    if not p.exists():
        warnings.warn(f"no calibration file {p}: verdicts without a resolution floor",
                      CalibrationWarning, stacklevel=2)
        return Resolution(None, None, f"no calibration file {p}")
    want = configuration(options, hill, radius)
    for entry in read_calibrations(p):
        if entry["configuration"] == want:
            iv = entry.get("interval")
            return Resolution(float(entry["log_E_a"]), entry.get("log_E_m"), entry["source"],
                              None if iv is None else (float(iv[0]), float(iv[1])))
    where = "the paper hill" if want["hill"]["kind"] == "paper" else f"this {want['hill']['kind']}"
    return Resolution(None, None, f"{p} holds no calibration for this configuration "
                                  f"({options.particles} robots, sensing "
                                  f"{options.sensing.value}, {where}, radius {radius:g}); "
                                  "python -m validation calibrate measures one")
