"""Physics against kinematic convergence on the fixed plans of tests/data (see
tests/data/make_plans.py for what each is), plus the ``python -m validation`` CLI.

Every plan runs with 12 particles (the same 12 starting points on both sides), settle
1.0 s, default controller. Tolerances, from what these plans measured (settle 1.0 s | the
settle time perturbed to 1.37 s | the diagnostic exact-slope sensing, settle 1.0 s):

| plan | kin log E_a | d log E_a | d log E_m | nominal end |
|---|---|---|---|---|
| convergent_topt_m2 | -1.100 | +0.012 / +0.012 / +0.004 | +0.006 / +0.005 / -0.001 | 0.0127 |
| divergent_straight | +0.994 | -0.027 / -0.027 / -0.007 | -0.027 / -0.026 / -0.011 | 0.0131 |
| jagged_rrt_m3 | -2.201 | +0.011 / +0.020 / +0.026 | +0.002 / +0.011 / +0.002 | 0.0052 |
| straight_p2 | -0.238 | +0.034 / +0.037 / +0.009 | +0.022 / +0.023 / +0.010 | 0.0191 |
| convergent_topt_m8 | -7.719 | +0.087 / +0.364 / -0.061 | +0.005 / +0.006 / +0.000 | 0.0009 |

so |d log E_a| <= 0.1, |d log E_m| <= 0.05 and nominal end within 0.03 plan units (0.3 m
on a 10 to 50 m path) are 1.5-3x the worst measured on the first four. For the suite's time
the first three run at 0.3 m/s, twice the default speed, a third to half the wall time; there
they measured d log E_a +0.013 / -0.025 / +0.004, d log E_m +0.016 / -0.031 / +0.006 and
nominal ends 0.0067 / 0.0068 / 0.0030, within the same margins. straight_p2 stays at the
default: at 0.3 m/s its nominal end measured 0.0244, too near the 0.03 to tell. A controller that
ignores theta, drives at the wrong speed or reads the slope in the wrong frame breaks all
three (the first version, with a caster that dragged, was off by 0.35 in end point and 0.44
in log E_a; with the caster fixed but the filter at 0.1 s instead of 0.3 s, jagged_rrt_m3
was off by 0.030). The strongly convergent m8 plan has its own test and tolerance.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from convnav.planfile import read_plan, write_plan
from tests.problems import FAST_FLAGS, fast_swarm
from validation.cli import main
from validation.compare import compare
from validation.verdict import Verdict

DATA = Path(__file__).resolve().parent / "data"
PLANS = ["convergent_topt_m2", "divergent_straight", "jagged_rrt_m3", "straight_p2"]
OPTIONS = fast_swarm(particles=12)
FASTER = ("convergent_topt_m2", "divergent_straight", "jagged_rrt_m3")  # at 0.3 m/s


@pytest.mark.parametrize("name", PLANS)
def test_physics_agrees_with_the_kinematic_prediction(name: str) -> None:
    options = replace(OPTIONS, target_speed_mps=0.3) if name in FASTER else OPTIONS
    c = compare(read_plan(DATA / f"{name}.json"), options=options)
    assert c.physics.valid, c.physics.invalid
    k, p = c.kinematic, c.physics
    if abs(k.log_E_a) > 0.5:
        assert np.sign(p.log_E_a) == np.sign(k.log_E_a)
    assert abs(c.delta_log_E_a) <= 0.1, c.delta_log_E_a
    assert abs(c.delta_log_E_m) <= 0.05, c.delta_log_E_m
    assert c.nominal_end_difference <= 0.03
    assert c.verdict is Verdict.AGREES
    # goal_reached is not compared: T-OPT plans end on the goal square's edge (here 0.249
    # against an edge at 0.25), where a millimetre decides it.


def test_strong_contraction_is_confirmed_down_to_the_resolution_floor() -> None:
    """T-OPT m2 on calibration pair 10 squeezes the cloud to kinematic log E_a -8.39: a line
    a fraction of a millimetre wide. In the 12-robot calibration physics measured -7.92 and
    -7.94 (two settle times): above the kinematic figure by ~0.5, within the floor (-6.34)
    plus the tolerance. The verdict is below_resolution: physics confirms the convergence
    down to what it can resolve. (The m8 plan of pair 6, physics -7.96 against kinematic
    -7.57, is 0.39 tighter than the model: a disagreement under the rule's lower edge.)"""
    c = compare(read_plan(DATA / "saturated_topt_m2.json"), options=OPTIONS)
    assert c.physics.valid
    assert c.kinematic.log_E_a < -8
    assert abs(c.delta_log_E_m) <= 0.05
    assert c.nominal_end_difference <= 0.02 and c.nominal_followed
    floor = c.resolution.log_E_a
    assert floor is not None and "12 robots" in c.resolution.source
    assert c.kinematic.log_E_a < floor
    assert c.kinematic.log_E_a - 0.15 <= c.physics.log_E_a <= floor + 0.15, c.physics.log_E_a
    assert c.verdict is Verdict.BELOW_RESOLUTION


def test_with_the_exact_slope_locomotion_alone_agrees() -> None:
    """The diagnostic ``sensing="exact"`` hands the robots the analytic gradient at their
    true positions: what disagreement remains is locomotion (wheels, contacts, turning).
    On the m8 plan it measured -0.061 in log E_a with 12 robots, +0.071 with the 5 used
    here (0.15 allowed); a controller that drove the wrong heading or speed fails it
    whatever the sensing."""
    c = compare(read_plan(DATA / "convergent_topt_m8.json"),
                options=replace(OPTIONS, particles=5, sensing="exact"))
    assert c.physics.valid
    assert abs(c.delta_log_E_a) <= 0.15, c.delta_log_E_a
    assert abs(c.delta_log_E_m) <= 0.05
    assert c.summary()["sensing"] == "exact"


def test_compare_cli_prints_the_documented_json(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["compare", str(DATA / "straight_p2.json"), "--particles", "5", "--json",
               *FAST_FLAGS])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["physics"]) == {"E_a", "E_m", "end", "goal_reached", "stopped",
                                   "stopped_particles", "nominal_stopped"}
    assert set(out["kinematic"]) == {"E_a", "E_m", "end", "goal_reached", "stopped",
                                     "stopped_particles", "linearized"}
    for side in ("kinematic", "physics"):
        assert len(out[side]["end"]) == 2
    # no particle stops on this plan, so the hull and the linearized prediction agree, up
    # to the start's pentagon of 5 particles against the circle's pi r^2
    kin = out["kinematic"]
    assert kin["stopped"] == 0 and kin["stopped_particles"] == []
    assert out["physics"]["stopped"] == 0 and out["physics"]["nominal_stopped"] is False
    pentagon = math.log(5 / (2 * math.pi) * math.sin(2 * math.pi / 5))
    assert abs(math.log(kin["E_a"]) - math.log(kin["linearized"]["E_a"]) - pentagon) < 0.05
    assert out["invalid_robots"] == [] and out["realtime_factor"] > 0
    assert out["verdict"] == "agrees"
    assert set(out["resolution"]) == {"log_E_a", "log_E_m", "source", "interval", "half_width"}
    assert out["near_floor"] is False and out["nominal_followed"] is True
    rc = main(["rollout", str(DATA / "straight_p2.json"), "--particles", "4", "--json",
               *FAST_FLAGS])
    assert rc == 0 and json.loads(capsys.readouterr().out)["invalid_robots"] == []


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "validation", *args], capture_output=True,
                          text=True, timeout=120)


def test_bad_plans_are_refused_with_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "convnav-plan/1", "hill": {"kind": "paper"}}')
    r = _run("compare", str(bad))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1

    plan = read_plan(DATA / "straight_p2.json")
    # A start at the domain's corner with a circle wider than the terrain's margin.
    off = replace(plan, start=(-2.0, 0.0), uncertainty_radius=0.4, waypoints=None)
    write_plan(off, tmp_path / "off.json")
    r = _run("rollout", str(tmp_path / "off.json"))
    assert r.returncode == 2 and "off the terrain" in r.stderr and "Traceback" not in r.stderr

    # A hill the testbed cannot build: a grid hill over a domain too large to sample.
    huge = json.loads((DATA / "straight_p2.json").read_text())
    ramp = np.add.outer(np.arange(8.0), np.arange(8.0))
    huge["hill"] = {"kind": "grid", "heights": ramp.tolist(), "x": [0, 2000],
                    "y": [0, 2000]}
    huge["start"], huge["goal"] = [10, 10], [20, 20]
    huge.pop("waypoints", None)
    (tmp_path / "huge.json").write_text(json.dumps(huge))
    r = _run("compare", str(tmp_path / "huge.json"))
    assert r.returncode == 2 and "hill.domain" in r.stderr and "Traceback" not in r.stderr


def test_a_robot_that_cannot_follow_its_plan_disagrees() -> None:
    """The third verdict on a fixed plan (agrees: the four plans above; below_resolution:
    the saturated m8 plan). A robot that reads its tilt from the accelerometer, which its
    own accelerations contaminate, disagrees on the jagged RRT plan (measured with 12
    robots: d log E_a +0.43, d log E_m +0.09; run here with 5, a configuration without a
    calibration, so without a floor)."""
    from validation.robot import ControllerGains

    shaky = fast_swarm(particles=5, gains=ControllerGains(tilt="accelerometer"))
    c = compare(read_plan(DATA / "jagged_rrt_m3.json"), options=shaky)
    assert c.resolution.log_E_a is None
    assert c.verdict is Verdict.DISAGREES and abs(c.delta_log_E_a) > 0.15
