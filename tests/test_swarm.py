"""validation.swarm: a swarm rollout runs in physics, keeps every robot upright and on the
terrain, moves the nominal robot along its plan, and reports what it measured.

Agreement with the kinematic figures is NOT asserted yet (see the module docstring): the
bound on the nominal's end point below is a sanity check (it fails if the robots drive the
wrong way, stall or tip), not the issue's agreement target."""

from __future__ import annotations

import numpy as np
import pytest

from convnav.errors import InvalidParameterError
from convnav.planners.shortest import straight_line_plan
from convnav.simulate import simulate
from tests.problems import PAPER
from validation.swarm import SwarmOptions, rollout


def test_rollout_runs_and_the_nominal_follows_its_plan() -> None:
    plan = straight_line_plan(PAPER, (-1.5, 0.3), (-0.5, 1.0))
    kin = simulate(plan, PAPER)
    res = rollout(plan, PAPER, SwarmOptions(particles=8))
    assert res.valid, res.invalid
    assert res.paths.shape[1] == 9 and np.all(np.isfinite(res.paths))
    start = np.asarray(plan.start)
    planned = np.linalg.norm(kin.end - start)
    # It went most of the way, in the planned direction (measured: 0.36 of 1.21 off).
    assert np.linalg.norm(res.end - kin.end) < 0.5 * planned
    assert np.dot(res.end - start, kin.end - start) > 0.5 * planned**2
    assert res.E_a > 0 and res.E_m > 0 and res.realtime_factor > 0


def test_bad_swarm_options_are_refused() -> None:
    with pytest.raises(InvalidParameterError, match="particles"):
        SwarmOptions(particles=2)
    with pytest.raises(InvalidParameterError, match="timestep"):
        SwarmOptions(timestep=0.0)
