"""validation.verdict: the rule applied exactly, the calibration file read strictly."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from validation.swarm import SwarmOptions
from validation.verdict import (
    TOLERANCE,
    CalibrationError,
    CalibrationWarning,
    Verdict,
    configuration,
    judge,
    nominal_followed,
    resolution_for,
)

A, B, D = Verdict.AGREES, Verdict.BELOW_RESOLUTION, Verdict.DISAGREES


@pytest.mark.parametrize(
    ("kin_a", "phys_a", "kin_m", "phys_m", "floor", "expect"),
    [
        (-2.0, -2.0 + TOLERANCE, 0.1, 0.1 - TOLERANCE, None, A),  # both at the bound
        (-2.0, -2.0 + TOLERANCE + 1e-9, 0.1, 0.1, None, D),  # just past it, no floor
        (-2.0, -2.0, 0.1, 0.1 + TOLERANCE + 1e-9, -6.0, D),  # E_m alone disagrees
        (-8.0, -6.0 + TOLERANCE, 0.0, 0.1, -6.0, B),  # physics reaches floor + tolerance
        (-8.0, -6.0 + TOLERANCE + 1e-9, 0.0, 0.1, -6.0, D),  # ... and just misses it
        (-8.0, -7.0, 0.0, 0.0 + TOLERANCE + 1e-9, -6.0, D),  # below, but E_m disagrees
        (-5.0, -4.0, 0.0, 0.0, -6.0, D),  # kinematic above the floor: no excuse
        (-6.0, -5.5, 0.0, 0.0, -6.0, D),  # exactly at the floor is not below it
        (-8.0, -8.0 - TOLERANCE, 0.0, 0.0, -6.0, B),  # physics tighter, at the lower edge
        (-8.0, -8.0 - TOLERANCE - 1e-9, 0.0, 0.0, -6.0, D),  # ... and just past it
        (-7.9, -9.5, 0.0, 0.0, -6.0, D),  # physics far tighter than the model: a bug
        (-8.0, -6.5, 0.0, 0.0, None, D),  # no calibration: no below_resolution
        (-8.0, -math.inf, 0.0, 0.0, -6.0, D),  # a collapsed physics cloud is not a figure
        (math.nan, -6.5, 0.0, 0.0, -6.0, D),
    ],
)
def test_the_rule_is_applied_exactly(kin_a: float, phys_a: float, kin_m: float,
                                     phys_m: float, floor: float | None,
                                     expect: Verdict) -> None:
    assert judge(kin_a, phys_a, kin_m, phys_m, floor) is expect


def test_a_nominal_robot_that_did_not_follow_its_plan_never_agrees() -> None:
    assert judge(-2.0, -2.0, 0.1, 0.1, -6.0) is A
    assert judge(-2.0, -2.0, 0.1, 0.1, -6.0, followed=False) is D
    assert judge(-8.0, -6.0, 0.0, 0.0, -6.0, followed=False) is D
    assert nominal_followed(0.05, 2.5, 0.01) and not nominal_followed(0.0501, 2.5, 0.01)
    assert nominal_followed(0.05, 0.3, 0.05) and not nominal_followed(0.0501, 0.3, 0.05)
    assert not nominal_followed(math.nan, 2.5, 0.05)


def _write(path: Path, entries: list[dict]) -> Path:
    path.write_text(json.dumps({"format": "convnav-physics-calibration/1",
                                "calibrations": entries}))
    return path


def test_the_floor_is_read_for_its_configuration_only(tmp_path: Path) -> None:
    o = SwarmOptions(particles=12)
    entry = {"configuration": configuration(o), "log_E_a": -6.25, "log_E_m": None,
             "source": "test"}
    p = _write(tmp_path / "c.json", [entry])
    r = resolution_for(o, p)
    assert (r.log_E_a, r.log_E_m, r.source) == (-6.25, None, "test")
    # Another robot count, another time step or the exact-slope diagnostic: no floor.
    for other in (SwarmOptions(particles=40), SwarmOptions(particles=12, timestep=0.0025),
                  SwarmOptions(particles=12, sensing="exact")):
        r = resolution_for(other, p)
        assert r.log_E_a is None and "no calibration for this configuration" in r.source


def test_a_missing_calibration_warns_and_gives_no_floor(tmp_path: Path) -> None:
    with pytest.warns(CalibrationWarning, match="no calibration file"):
        r = resolution_for(SwarmOptions(), tmp_path / "absent.json")
    assert r.log_E_a is None


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("{", "not valid JSON"),
        ("[]", "`format` must be"),
        ('{"format": "convnav-physics-calibration/1"}', "`calibrations` must be a list"),
        ('{"format": "convnav-physics-calibration/1", "calibrations": [{"log_E_a": 1}]}',
         "`calibrations[0]`"),
        ('{"format": "convnav-physics-calibration/1", "calibrations": [{"configuration": {},'
         ' "log_E_a": "x", "log_E_m": null, "source": "s"}]}', "`calibrations[0]`"),
    ],
)
def test_a_corrupt_calibration_is_refused(tmp_path: Path, text: str, needle: str) -> None:
    p = tmp_path / "bad.json"
    p.write_text(text)
    with pytest.raises(CalibrationError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        resolution_for(SwarmOptions(), p)


def test_the_package_calibration_covers_the_default_configuration() -> None:
    r = resolution_for(SwarmOptions())
    assert r.log_E_a is not None and r.log_E_a < -4.0
    assert "python -m validation calibrate" in r.source


def test_a_comparison_on_the_floors_edge_says_so() -> None:
    """near_floor: the verdict would change with the floor somewhere in its interval."""
    from types import SimpleNamespace

    from validation.compare import Comparison
    from validation.verdict import Resolution

    def cmp(phys: float, interval: tuple[float, float] | None) -> Comparison:
        kin = SimpleNamespace(log_E_a=-9.0, log_E_m=0.0, end=np.zeros(2), path_length=2.0)
        ph = SimpleNamespace(log_E_a=phys, log_E_m=0.0, end=np.zeros(2))
        plan = SimpleNamespace(goal_half_width=0.05)
        return Comparison(plan, kin, ph, SwarmOptions(),  # type: ignore[arg-type]
                          Resolution(-7.0, None, "test", interval))

    # physics -6.9 lies within floor + 0.15 = -6.85: below_resolution; a floor of -7.1 (in
    # the interval) gives -6.95 < -6.9: disagrees, so the verdict is on the edge
    assert cmp(-6.9, (-7.1, -6.9)).verdict is B and cmp(-6.9, (-7.1, -6.9)).near_floor
    assert not cmp(-7.5, (-7.1, -6.9)).near_floor  # far inside either way
    assert not cmp(-6.9, None).near_floor  # no interval: nothing to say
    r = Resolution(-7.0, None, "s", (-7.2, -6.8))
    assert r.half_width == pytest.approx(0.2) and r.text() == "floor log E_a -7.00 ± 0.20"
