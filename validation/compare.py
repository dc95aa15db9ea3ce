"""A plan's kinematic prediction (``convnav.simulate``) beside its physics swarm rollout.

Both use the same particles: robot i of the swarm starts where particle i of the kinematic
simulation does (``circle_particles``, the plan's radius), so end points compare robot by
robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from convnav.errors import json_number
from convnav.hill import Hill
from convnav.plan import Plan
from convnav.simulate import SimulationResult, simulate
from validation.swarm import SwarmOptions, SwarmResult, default_time_scale, rollout
from validation.terrain import Terrain, build_terrain
from validation.verdict import Resolution, Verdict, judge, nominal_followed, resolution_for


@dataclass(frozen=True)
class Comparison:
    """Kinematic and physics figures of one plan side by side, and the verdict against the
    testbed's resolution floor (``validation.verdict``)."""

    plan: Plan
    kinematic: SimulationResult
    physics: SwarmResult
    options: SwarmOptions
    resolution: Resolution = field(default_factory=lambda: Resolution(None, None,
                                                                      "not looked up"))

    @property
    def verdict(self) -> Verdict:
        """agrees, below_resolution or disagrees (the rule of ``validation.verdict``)."""
        return judge(self.kinematic.log_E_a, self.physics.log_E_a, self.kinematic.log_E_m,
                     self.physics.log_E_m, self.resolution.log_E_a,
                     followed=self.nominal_followed)

    @property
    def near_floor(self) -> bool:
        """The verdict would differ with the floor anywhere in its confidence interval
        (``Resolution.interval``): the comparison sits on the floor's edge."""
        iv = self.resolution.interval
        if iv is None or self.resolution.log_E_a is None:
            return False
        return any(judge(self.kinematic.log_E_a, self.physics.log_E_a, self.kinematic.log_E_m,
                         self.physics.log_E_m, f, followed=self.nominal_followed)
                   is not self.verdict for f in iv)

    @property
    def nominal_followed(self) -> bool:
        """The nominal robot ended within the goal half width or 2% of the path length of
        the kinematic end (``validation.verdict.nominal_followed``): it followed its plan."""
        return nominal_followed(self.nominal_end_difference, self.kinematic.path_length,
                                self.plan.goal_half_width)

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

        lin = self.kinematic.linearized
        kinematic = {**side(self.kinematic), "stopped": len(self.kinematic.stalled),
                     "stopped_particles": sorted(s.particle for s in self.kinematic.stalled),
                     "linearized": {"E_a": json_number(lin.E_a), "E_m": json_number(lin.E_m)}}
        robots = [j for j in self.physics.stopped if j > 0]
        physics = {**side(self.physics), "stopped": len(robots), "stopped_particles": robots,
                   "nominal_stopped": 0 in self.physics.stopped}
        return {"kinematic": kinematic, "physics": physics,
                "realtime_factor": json_number(self.physics.realtime_factor),
                "invalid_robots": list(self.physics.invalid),
                "delta_log_E_a": json_number(self.delta_log_E_a),
                "delta_log_E_m": json_number(self.delta_log_E_m),
                "nominal_end_difference": self.nominal_end_difference,
                "nominal_followed": self.nominal_followed,
                "end_differences": self.end_differences.tolist(),
                "time_scale": self.physics.time_scale,
                "sensing": self.options.sensing,
                "verdict": self.verdict.value, "near_floor": self.near_floor,
                "resolution": self.resolution.to_json()}


def compare(plan: Plan, hill: Hill | None = None, options: SwarmOptions | None = None,
            terrain: Terrain | None = None, *,
            resolution: Resolution | None = None) -> Comparison:
    """Simulate the plan kinematically and in physics with the same particles, and judge
    the comparison against ``resolution`` (default: the package's calibration for these
    options, this hill and the plan's radius, ``validation.verdict.resolution_for``). The
    hill, the terrain and the kinematic simulation are each built once: the rollout's time
    scale comes from the kinematic segment starts."""
    hill = hill or plan.build_hill()
    o = (options or SwarmOptions()).for_hill(hill)
    terrain = terrain or build_terrain(hill, o.terrain)  # refuses what physics cannot build
    floor = resolution if resolution is not None else resolution_for(
        o, hill=hill, radius=plan.radius)
    kin = simulate(plan, hill, particles=o.particles, keep_trajectories=True)
    k = default_time_scale(plan, hill, o, boundaries=kin.boundaries)
    phys = rollout(plan, hill, o, terrain=terrain, time_scale=k)
    return Comparison(plan, kin, phys, o, floor)
