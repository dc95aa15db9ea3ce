"""A plan's kinematic prediction (``convnav.simulate``) beside its physics swarm rollout.

Both use the same particles: robot i of the swarm starts where particle i of the kinematic
simulation does (``circle_particles``, the plan's radius), so end points compare robot by
robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from convnav.errors import json_number
from convnav.hill import Hill
from convnav.plan import Plan
from convnav.simulate import SimulationResult, simulate
from validation.swarm import SwarmOptions, SwarmResult, rollout
from validation.terrain import Terrain, build_terrain


@dataclass(frozen=True)
class Comparison:
    """Kinematic and physics figures of one plan side by side."""
    plan: Plan
    kinematic: SimulationResult
    physics: SwarmResult
    options: SwarmOptions

    @property
    def nominal_end_difference(self) -> float:
        """|physics nominal end - kinematic nominal end| in plan units."""
        return float(np.linalg.norm(self.physics.end - self.kinematic.end))

    @property
    def end_differences(self) -> NDArray[np.float64]:
        """Per particle (n,), |physics end - kinematic end| in plan units."""
        return np.asarray(np.linalg.norm(self.physics.particle_ends
                                         - self.kinematic.particle_ends, axis=1))

    @property
    def delta_log_E_a(self) -> float:
        """physics log E_a - kinematic log E_a."""
        return self.physics.log_E_a - self.kinematic.log_E_a

    @property
    def delta_log_E_m(self) -> float:
        """physics log E_m - kinematic log E_m."""
        return self.physics.log_E_m - self.kinematic.log_E_m

    def summary(self) -> dict[str, Any]:
        """The ``--json`` object of ``python -m validation compare``."""
        def side(r: Any) -> dict[str, Any]:
            return {"E_a": json_number(r.E_a), "E_m": json_number(r.E_m), "end": r.end.tolist(),
                    "goal_reached": bool(r.goal_reached)}

        return {"kinematic": side(self.kinematic), "physics": side(self.physics),
                "realtime_factor": json_number(self.physics.realtime_factor),
                "invalid_robots": list(self.physics.invalid),
                "delta_log_E_a": json_number(self.delta_log_E_a),
                "delta_log_E_m": json_number(self.delta_log_E_m),
                "nominal_end_difference": self.nominal_end_difference,
                "end_differences": self.end_differences.tolist(),
                "time_scale": self.physics.time_scale,
                "sensing": self.options.sensing}


def compare(plan: Plan, hill: Hill | None = None, options: SwarmOptions | None = None,
            terrain: Terrain | None = None) -> Comparison:
    """Simulate the plan kinematically and in physics with the same particles."""
    o = options or SwarmOptions()
    hill = hill or plan.build_hill()
    terrain = terrain or build_terrain(hill, o.scale)  # refuses what physics cannot build
    kin = simulate(plan, hill, particles=o.particles, keep_trajectories=True)
    phys = rollout(plan, hill, o, terrain=terrain)
    return Comparison(plan, kin, phys, o)
