"""Diagnostic: what the robots' slope sensing gets wrong along one plan.

Rolls the plan out with the swarm and records, every control step, each robot's filtered
slope estimate (the onboard controller's own up-axis, turned into grad h) beside the
analytic gradient at the robot's true position. Prints the direction error (rms, and the
part common to all robots), the part that differs between robots, its autocorrelation in
control steps, and the physics log E_a. The robots never see the analytic gradient: it is
read here, outside the controller, for the diagnosis only.

    .venv/bin/python benchmarks/sensing.py PLAN.json [--particles 40] [--sensing onboard]
        [--timestep 0.00125]
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from convnav.planfile import read_plan
from validation import robot
from validation.swarm import DEFAULT_TIMESTEP_S, SwarmOptions, at_timestep, rollout

LAGS = (1, 5, 10, 30, 100, 300)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plan")
    ap.add_argument("--particles", type=int, default=40)
    ap.add_argument("--sensing", default="onboard", choices=("onboard", "exact"))
    ap.add_argument("--timestep", type=float, default=DEFAULT_TIMESTEP_S,
                    help="physics step [s]; the control period stays 10 ms")
    args = ap.parse_args()
    plan = read_plan(args.plan)
    hill = plan.build_hill()
    sensed: list[np.ndarray] = []
    positions: list[np.ndarray] = []
    command = robot.OnboardController.command

    def recording(self: robot.OnboardController, *a: Any, **kw: Any) -> Any:
        out = command(self, *a, **kw)
        k = -(self.scale.horizontal_m / self.scale.vertical_m) / self.up[:, 2]
        sensed.append(np.stack([self.up[:, 0] * k, self.up[:, 1] * k], axis=-1))
        return out

    robot.OnboardController.command = recording  # type: ignore[method-assign]
    try:
        options = at_timestep(SwarmOptions(particles=args.particles, sensing=args.sensing),
                              args.timestep)
        res = rollout(plan, hill, options, observer=lambda t, p: positions.append(p.copy()))
    finally:
        robot.OnboardController.command = command  # type: ignore[method-assign]
    # the estimate of step i + 1 is made from the state reached after step i
    est = np.array(sensed[1:])
    pos = np.array(positions[:-1])
    true = hill.gradient(pos.reshape(-1, 2)).reshape(pos.shape)
    err = np.angle(np.exp(1j * (np.arctan2(est[..., 1], est[..., 0])
                                - np.arctan2(true[..., 1], true[..., 0]))))
    print(f"{args.plan}: {est.shape[1]} robots, {est.shape[0]} control steps, "
          f"sensing {args.sensing}, physics step {args.timestep * 1e3:g} ms")
    print(f"  direction error rms {np.sqrt(np.mean(err ** 2)):.2e} rad, common to all robots "
          f"{np.mean(err):+.2e} rad")
    dev = err - err.mean(axis=1, keepdims=True)
    print(f"  between robots: rms {np.sqrt(np.mean(dev ** 2)):.2e} rad")
    x = dev - dev.mean(axis=0)
    var = np.mean(x * x)
    ac = [float(np.mean(x[:-lag] * x[lag:]) / var) for lag in LAGS if lag < len(x)]
    print("  its autocorrelation at " + ", ".join(
        f"{lag}: {a:.2f}" for lag, a in zip(LAGS, ac, strict=False)) + " control steps")
    print(f"  physics log E_a {np.log(res.E_a):+.3f}")


if __name__ == "__main__":
    main()
