"""The kinematic side of heading noise: a stochastic particle simulation of the same errors
the physics robots make, for many realizations.

The onboard controller (``validation.robot``) steers to the direction of the sensed
gradient plus theta_k. Its gradient comes from the chassis tilt, turned into the world frame
with the robot's own heading, and low-passed (time constant ``filter_tau_s``, 0.3 s); its
heading error is the sensed target minus the sensed yaw. A heading sensor error e(t) (a
compass offset, a gyro's random walk, white noise) therefore enters both: the target moves
by the low-passed error and the yaw by the error itself, so the heading error the
controller acts on is off by the high-passed error

    u(t) = LPF[e](t) - e(t).

The filter runs on the up-axis, a vector, so LPF[e] is arg LPF[exp(i e)] and the sensed
slope is |LPF[exp(i e)]| times the true one: white noise of std sigma makes the robot
read the slope exp(-sigma^2 / 2) as steep (1.5% less at 10 degrees), which changes its
speed alpha |grad h|^(1 - p) by a factor that wanders per robot. The model carries both.

The robot turns through its heading loop, which this model runs as the robot does, per
control step: the turn rate is the target's rate (the feedforward, here d LPF[e] / dt) plus
PI on the error (``heading_kp``, ``heading_ki`` of ``ControllerGains``, the integral
bounded as the robot bounds it), so the true heading's offset from the true target is

    d' = LPF[e]' + kp (u - d) + ki int (u - d) dt.

The loop passes slow errors and smooths fast ones: white noise per 10 ms step reaches the
heading at about a fifth of its size (kp dt = 0.08). A constant offset cancels exactly (the
controller needs the heading only relative to the slope it senses), and slow drift nearly
so: that is what the physics measures, and what this model predicts. Each realization draws
every particle's error sequence from the seed, per control step (10 ms of physics time,
``time_scale`` times that in plan time), and integrates the power field with theta_k + d by
Heun's method at the control step.

Until 2026-12-22 the model applied u to the heading directly (an infinitely fast heading
loop); at the default physics step that predicted 0.3-0.4 more loss under 10 degrees of
white noise than physics measured (``benchmarks/results_noise.txt``). Until the same day's
later change it filtered the angle e and left the speed alone.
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
from validation.robot import ControllerGains, Filter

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


class HeadingLoop:
    """The heading offset d and the slope-magnitude factor m that a heading sensor error e
    makes, one control step at a time: the tilt filter, the turn-rate feedforward and the PI
    loop of ``validation.robot.OnboardController``, as in the module's docstring.

    The robot filters the sensed up-axis, a vector, not an angle: its horizontal part is
    the true one turned by e, so the filter (the first-order stage, or the lag-free pair
    2 y1 - y2 where ``gains.filter`` says so) runs on z = exp(i e), the target moves by
    arg LPF[z] and the sensed slope is |LPF[z]| times the true one (``magnitude``; the
    mean of cos e, exp(-sigma^2 / 2) under white noise of std sigma). For small e this is
    LPF[e] and 1. ``e0``: the settled error (the filter starts at it, d at 0)."""

    def __init__(self, e0: FloatArray, gains: ControllerGains, dt: float) -> None:
        self.g, self.dt = gains, dt
        self.beta = dt / (gains.filter_tau_s + dt)
        self.bound = gains.max_turn_rate / max(gains.heading_ki, 1e-9)  # as the robot's
        self.lag_free = gains.filter is Filter.LAG_FREE
        self.e = np.array(e0, dtype=float)
        self.y1 = np.exp(1j * self.e)
        self.y2 = self.y1.copy()
        self.u = np.zeros_like(self.e)  # arg LPF[z] - e: the target's offset from e
        self.magnitude = np.ones_like(self.e)
        self.d = np.zeros_like(self.e)
        self.integral = np.zeros_like(self.e)

    def step(self, e: FloatArray) -> FloatArray:
        """d after one control step with sensor error ``e`` (``magnitude`` updated too)."""
        g = self.g
        z = np.exp(1j * e)
        self.y1 = self.y1 + self.beta * (z - self.y1)
        self.y2 = self.y2 + self.beta * (self.y1 - self.y2)
        lpf = 2.0 * self.y1 - self.y2 if self.lag_free else self.y1
        u = np.angle(lpf * np.conj(z))  # the filtered direction relative to e: small
        ff = ((e - self.e) + (u - self.u)) / self.dt  # the target's rate: the feedforward
        self.e, self.u, self.magnitude = np.array(e, dtype=float), u, np.abs(lpf)
        err = u - self.d
        self.integral = np.clip(self.integral + err * self.dt, -self.bound, self.bound)
        self.d = self.d + self.dt * (ff + g.heading_kp * err + g.heading_ki * self.integral)
        return self.d


def noisy_kinematic(plan: Plan, hill: Hill, imp: Imperfections, time_scale: float,
                    particles: int = 40, realizations: int = 20,
                    gains: ControllerGains | None = None) -> NoisyPrediction:
    """The stochastic kinematic prediction of ``plan`` under ``imp``'s heading errors (its
    other levels are ignored here), ``realizations`` clouds of ``particles`` (+ nominal),
    for a robot with these controller ``gains`` (default: ``ControllerGains()``)."""
    g = gains if gains is not None else ControllerGains()
    rng = np.random.default_rng([imp.seed, 2])
    n = particles + 1
    dt_real = CONTROL_PERIOD_S
    h = dt_real * time_scale  # plan seconds per control step
    start = np.asarray(plan.start, dtype=float)
    q0 = np.vstack([start[None], circle_particles(start, plan.radius, particles)])
    q = np.broadcast_to(q0, (realizations, n, 2)).copy()
    rad = math.radians
    bias = rng.normal(0.0, 1.0, (realizations, n)) * rad(imp.heading_bias_deg)
    walk = np.zeros((realizations, n))
    e = bias + walk
    loop = HeadingLoop(e, g, dt_real)  # settled, as the robots are after their settle time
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
        theta = seg.theta[k] + loop.step(e)
        # the robot's speed alpha |grad h|^(1 - p) with the sensed slope m |grad h|
        alpha = seg.alpha[k] * loop.magnitude ** (1.0 - seg.p[k])
        v1 = power_field(hill, q, theta, seg.p[k], alpha)
        v2 = power_field(hill, q + step * v1, theta, seg.p[k], alpha)
        q = q + 0.5 * step * (v1 + v2)
        t += step
    la, lm = np.empty(realizations), np.empty(realizations)
    for r in range(realizations):
        ea, em = convergence_ratios(q[r, 0], q[r, 1:], plan.radius)
        la[r] = math.log(ea) if ea > 0 else -math.inf
        lm[r] = math.log(em) if em > 0 else -math.inf
    return NoisyPrediction(la, lm, q[:, 0].copy())
