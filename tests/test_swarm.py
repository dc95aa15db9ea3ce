"""validation.swarm: a rollout keeps every robot upright, reports what it measured, and names
every robot that fails instead of dropping it."""

from __future__ import annotations

import numpy as np
import pytest

from convnav.errors import InvalidParameterError
from convnav.plan import Plan, Segments
from convnav.planners.shortest import straight_line_plan
from convnav.simulate import convergence_ratios, simulate
from tests.problems import PAPER, fast_swarm
from validation.robot import ControllerGains
from validation.swarm import SwarmOptions, at_timestep, rollout


def test_rollout_reports_paths_and_figures() -> None:
    plan = straight_line_plan(PAPER, (-1.5, 0.3), (-0.5, 1.0))
    res = rollout(plan, PAPER, fast_swarm(particles=6, record_every=10))
    assert res.valid, res.invalid
    assert res.paths.shape[1:] == (7, 2) and np.all(np.isfinite(res.paths))
    assert res.quats.shape == (res.paths.shape[0], 7, 4)
    # Samples every 10 control steps (0.1 s), and the last one at the plan's end.
    assert res.times[1] == pytest.approx(0.1)
    assert res.times[-1] == pytest.approx(res.simulated_s - 1.0, abs=0.011)
    np.testing.assert_allclose(res.paths[0, 1:], res.paths[0, 0]
                               + 0.05 * np.c_[np.cos(np.arange(6) * np.pi / 3),
                                              np.sin(np.arange(6) * np.pi / 3)], atol=2e-3)
    assert res.realtime_factor > 0
    # The figures are those of the reported ends, and they track the kinematic prediction
    # of this short, gently divergent plan (measured: d log E_a -0.028, d log E_m -0.025,
    # nominal end 0.013 plan units apart).
    e_a, e_m = convergence_ratios(res.end, res.particle_ends, plan.radius)
    assert (res.E_a, res.E_m) == pytest.approx((e_a, e_m), rel=1e-12)
    kin = simulate(plan, PAPER, particles=6)
    assert abs(res.log_E_a - kin.log_E_a) < 0.1 and abs(res.log_E_m - kin.log_E_m) < 0.1
    assert float(np.linalg.norm(res.end - kin.end)) < 0.03
    assert res.goal_reached == kin.goal_reached


def test_robots_that_fail_are_named_not_dropped() -> None:
    """A plan that drives straight downhill off the map's edge: every robot leaves the
    heightfield (and falls off it), each is reported by name with its reason, and the
    rollout is marked invalid rather than measured on the survivors."""
    seg = Segments(theta=[np.pi], p=[1.0], alpha=[0.01], duration=[60.0])
    plan = Plan(hill=PAPER.spec(), start=(-1.8, 0.2), goal=(-1.8, 0.1), segments=seg)
    res = rollout(plan, PAPER, fast_swarm(particles=4), time_scale=5.0)
    assert not res.valid
    names = [line.split(":")[0] for line in res.invalid]
    assert sorted(names) == ["nominal", "r001", "r002", "r003", "r004"]
    assert all(line.split(":", 1)[1].strip() for line in res.invalid)


def test_the_control_period_stays_10_ms_whatever_the_time_step() -> None:
    assert SwarmOptions().timestep * SwarmOptions().control_every == pytest.approx(0.01)
    for dt, every in ((0.005, 2), (0.0025, 4), (0.00125, 8), (0.01, 1)):
        o = at_timestep(SwarmOptions(particles=5), dt)
        assert (o.timestep, o.control_every, o.particles) == (dt, every, 5)
    for bad in (0.003, 0.02, 0.0):
        with pytest.raises(InvalidParameterError, match="timestep"):
            at_timestep(SwarmOptions(), bad)


def test_bad_swarm_options_are_refused() -> None:
    with pytest.raises(InvalidParameterError, match="particles"):
        SwarmOptions(particles=2)
    with pytest.raises(InvalidParameterError, match="timestep"):
        SwarmOptions(timestep=0.0)
    with pytest.raises(InvalidParameterError, match="sensing"):
        SwarmOptions(sensing="gps")
    with pytest.raises(InvalidParameterError, match="tilt"):
        ControllerGains(tilt="gyro")
    with pytest.raises(InvalidParameterError, match="max_turn_rate"):
        ControllerGains(max_turn_rate=-1.0)
    plan = straight_line_plan(PAPER, (-1.5, 0.3), (-0.5, 1.0))
    with pytest.raises(InvalidParameterError, match="time_scale"):
        rollout(plan, PAPER, SwarmOptions(particles=3), time_scale=float("nan"))
