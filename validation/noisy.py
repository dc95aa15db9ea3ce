"""The kinematic side of heading noise: a stochastic particle simulation of the same errors
the physics robots make, for many realizations.

The onboard controller (``validation.robot``) steers to the direction of the sensed
gradient plus theta_k. Its gradient comes from the chassis tilt, turned into the world frame
with the robot's own heading, and low-passed (time constant ``filter_tau_s``, 0.3 s); its
heading error is the sensed target minus the sensed yaw. A heading sensor error e(t) (a
compass offset, a gyro's random walk, white noise) therefore enters both: the target moves
by the low-passed error and the yaw by the error itself, so the robot's true heading
relative to the true gradient is off by

    delta(t) = LPF[e](t) - e(t),

a high-passed error. A constant offset cancels exactly (the controller needs the heading
only relative to the slope it senses), and slow drift nearly so: that is what the physics
measures, and what this model predicts. Each realization draws every particle's error
sequence from the seed, per control step (10 ms of physics time, ``time_scale`` times that
in plan time), and integrates the power field with theta_k + delta by Heun's method at the
control step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from convnav.controller import power_field
from convnav.hill import Hill
from convnav.plan import Plan
from convnav.simulate import circle_particles, convergence_ratios
from validation.imperfections import Imperfections

FloatArray = NDArray[np.float64]
CONTROL_PERIOD_S = 0.01


@dataclass(frozen=True)
class NoisyPrediction:
    """log E_a and log E_m of each realization (R,), and the nominal ends (R, 2)."""

    log_E_a: FloatArray
    log_E_m: FloatArray
    ends: FloatArray

    @property
    def median_log_E_a(self) -> float:
        """The median over realizations."""
        return float(np.median(self.log_E_a))


def noisy_kinematic(plan: Plan, hill: Hill, imp: Imperfections, time_scale: float,
                    particles: int = 40, realizations: int = 20,
                    filter_tau_s: float = 0.3) -> NoisyPrediction:
    """The stochastic kinematic prediction of ``plan`` under ``imp``'s heading errors (its
    other levels are ignored here), ``realizations`` clouds of ``particles`` (+ nominal)."""
    rng = np.random.default_rng([imp.seed, 2])
    n = particles + 1
    dt_real = CONTROL_PERIOD_S
    h = dt_real * time_scale  # plan seconds per control step
    beta = dt_real / (filter_tau_s + dt_real)
    start = np.asarray(plan.start, dtype=float)
    q0 = np.vstack([start[None], circle_particles(start, plan.radius, particles)])
    q = np.broadcast_to(q0, (realizations, n, 2)).copy()
    rad = math.radians
    bias = rng.normal(0.0, 1.0, (realizations, n)) * rad(imp.heading_bias_deg)
    walk = np.zeros((realizations, n))
    e = bias + walk
    lpf = e.copy()  # the filter starts settled, as the robots do after their settle time
    seg = plan.segments
    ends = np.cumsum(seg.duration)
    t = 0.0
    k = 0
    while k < len(seg):
        step = min(h, float(ends[k]) - t)
        if step <= 1e-12 * max(h, 1.0):
            k += 1
            continue
        walk = walk + rng.normal(0.0, 1.0, walk.shape) * rad(imp.heading_walk_deg) * math.sqrt(
            dt_real)
        e = bias + walk + rng.normal(0.0, 1.0, walk.shape) * rad(imp.heading_noise_deg)
        lpf = lpf + beta * (e - lpf)
        theta = seg.theta[k] + (lpf - e)
        v1 = power_field(hill, q, theta, seg.p[k], seg.alpha[k])
        v2 = power_field(hill, q + step * v1, theta, seg.p[k], seg.alpha[k])
        q = q + 0.5 * step * (v1 + v2)
        t += step
    la, lm = np.empty(realizations), np.empty(realizations)
    for r in range(realizations):
        ea, em = convergence_ratios(q[r, 0], q[r, 1:], plan.radius)
        la[r] = math.log(ea) if ea > 0 else -math.inf
        lm[r] = math.log(em) if em > 0 else -math.inf
    return NoisyPrediction(la, lm, q[:, 0].copy())
