"""Swarm rollouts in MuJoCo: the nominal robot and n perturbed copies follow a plan using
only their own sensors (IMU tilt, heading, wheel encoders, clock).

Status: the rollout runs and reports physics E_a, E_m, end points and invalid robots, but
its agreement with the kinematic prediction is not yet what issue 5 asks for: on a
straight-line test plan the nominal robot ends ~0.35 plan units downhill of the kinematic
end (a systematic downhill heading bias on side slopes). Tuning the onboard controller is
the next step; no test claims agreement yet.

Time scale. Plans are slow (T-OPT's grid moves ~0.05 plan units per 50 s). A rollout runs
the plan ``time_scale`` times faster: segment k lasts duration_k / time_scale real seconds
and its speed is multiplied by time_scale; both are the same path. The default time scale
puts the plan's fastest segment at ``target_speed_mps`` (0.3 m/s), well below the wheels'
limit (40 rad/s x 4 cm = 1.6 m/s).

Onboard controller, per robot, every ``control_every`` physics steps:
- low-pass filter the accelerometer (time constant 0.1 s) and estimate grad h;
- desired heading = angle(grad h) + theta_k; desired speed = alpha_k |grad h|^(1 - p_k),
  times L (metres per plan unit) and the time scale;
- a catch-up term on the distance the wheels say the robot has covered against what the
  plan had covered by now (proprioception, not position);
- forward speed and turn rate limited separately, then mapped to wheel speeds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from convnav.errors import check_integer, check_number
from convnav.geometry import convex_hull_area
from convnav.hill import Hill
from convnav.plan import Plan
from convnav.simulate import circle_particles
from validation.robot import gradient_estimate, yaw_from_quat
from validation.scene import WHEEL_RADIUS_M, build_scene, robot_name
from validation.terrain import Terrain, TerrainScale, build_terrain

HALF_TRACK_M = 0.07


@dataclass(frozen=True)
class SwarmOptions:
    particles: int = 40
    timestep: float = 0.005
    control_every: int = 2
    settle_s: float = 1.0
    target_speed_mps: float = 0.3
    heading_gain: float = 4.0
    max_turn_rate: float = 3.0
    max_speed_mps: float = 0.6
    catch_up_gain: float = 1.0
    filter_tau_s: float = 0.1
    scale: TerrainScale = field(default_factory=TerrainScale)

    def __post_init__(self) -> None:
        check_integer("particles", self.particles, low=3)
        check_integer("control_every", self.control_every, low=1)
        for name in ("timestep", "target_speed_mps", "heading_gain", "max_turn_rate",
                     "max_speed_mps", "filter_tau_s"):
            check_number(name, getattr(self, name), low=0.0, strict=True)
        check_number("settle_s", self.settle_s, low=0.0)
        check_number("catch_up_gain", self.catch_up_gain, low=0.0)


@dataclass(frozen=True)
class SwarmResult:
    """Physics figures in plan units. ``paths`` (T, n + 1, 2) at control steps; robot 0 is
    the nominal. ``invalid`` names robots that tipped, left the terrain or went NaN."""

    E_a: float
    E_m: float
    goal_reached: bool
    end: NDArray[np.float64]
    particle_ends: NDArray[np.float64]
    paths: NDArray[np.float64]
    times: NDArray[np.float64]
    invalid: list[str]
    time_scale: float
    wall_s: float
    simulated_s: float

    @property
    def valid(self) -> bool:
        return not self.invalid

    @property
    def realtime_factor(self) -> float:
        return self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf

    @property
    def log_E_a(self) -> float:
        return math.log(self.E_a) if self.E_a > 0 else -math.inf

    @property
    def log_E_m(self) -> float:
        return math.log(self.E_m) if self.E_m > 0 else -math.inf


def default_time_scale(plan: Plan, hill: Hill, options: SwarmOptions) -> float:
    """The speed-up that puts the plan's fastest segment start at target_speed_mps."""
    from convnav.controller import speed
    from convnav.simulate import simulate

    b = simulate(plan, hill, particles=3).boundaries[:-1]
    s = plan.segments
    fastest = float(np.max(speed(hill, b, s.p, s.alpha))) * options.scale.horizontal_m
    return options.target_speed_mps / fastest if fastest > 0 else 1.0


def rollout(plan: Plan, hill: Hill | None = None, options: SwarmOptions | None = None,
            terrain: Terrain | None = None, time_scale: float | None = None) -> SwarmResult:
    """Run the swarm through the plan in MuJoCo and measure E_a, E_m in plan units."""
    import time

    import mujoco

    o = options or SwarmOptions()
    hill = hill or plan.build_hill()
    terrain = terrain or build_terrain(hill, o.scale)
    k = time_scale or default_time_scale(plan, hill, o)
    n = o.particles + 1
    starts = np.vstack([np.asarray(plan.start)[None],
                        circle_particles(np.asarray(plan.start), plan.radius, o.particles)])
    g0 = hill.gradient(np.asarray(plan.start))
    yaw0 = math.atan2(g0[1], g0[0]) + float(plan.segments.theta[0])
    model = build_scene(terrain, starts, np.full(n, yaw0), o.timestep)
    data = mujoco.MjData(model)
    names = [robot_name(i) for i in range(n)]
    acc_adr = np.array([model.sensor_adr[model.sensor(f"{r}_acc").id] for r in names])
    quat_adr = np.array([model.sensor_adr[model.sensor(f"{r}_quat").id] for r in names])
    enc_l = np.array([model.sensor_adr[model.sensor(f"{r}_enc_l").id] for r in names])
    enc_r = np.array([model.sensor_adr[model.sensor(f"{r}_enc_r").id] for r in names])
    body = np.array([model.body(r).id for r in names])
    act_l = np.array([model.actuator(f"{r}_wheel_l").id for r in names])
    act_r = np.array([model.actuator(f"{r}_wheel_r").id for r in names])
    L, S = o.scale.horizontal_m, o.scale.vertical_m
    seg = plan.segments
    ends_real = np.cumsum(seg.duration) / k
    dt_ctrl = o.timestep * o.control_every
    beta = dt_ctrl / (o.filter_tau_s + dt_ctrl)
    wall0 = time.perf_counter()
    for _ in range(round(o.settle_s / o.timestep)):
        mujoco.mj_step(model, data)
    acc_f = data.sensordata[acc_adr[:, None] + np.arange(3)].copy()
    enc0 = 0.5 * (data.sensordata[enc_l] + data.sensordata[enc_r]) * WHEEL_RADIUS_M
    planned = np.zeros(n)  # distance each robot's plan has covered by now [m]
    t = 0.0
    paths, times = [data.xpos[body, :2] / L], [0.0]
    total = float(ends_real[-1])
    steps = math.ceil(total / dt_ctrl)
    for _ in range(steps):
        kseg = min(int(np.searchsorted(ends_real, t, side="right")), len(seg) - 1)
        acc = data.sensordata[acc_adr[:, None] + np.arange(3)]
        acc_f += beta * (acc - acc_f)
        quat = data.sensordata[quat_adr[:, None] + np.arange(4)]
        yaw = yaw_from_quat(quat)
        grad = gradient_estimate(acc_f, yaw, L, S)
        gn = np.linalg.norm(grad, axis=1)
        heading = np.arctan2(grad[:, 1], grad[:, 0]) + seg.theta[kseg]
        v_plan = seg.alpha[kseg] * gn ** (1.0 - seg.p[kseg]) * L * k  # m/s
        travelled = 0.5 * (data.sensordata[enc_l] + data.sensordata[enc_r]) * WHEEL_RADIUS_M \
            - enc0
        lag = planned - travelled
        v = np.clip(v_plan + o.catch_up_gain * lag, 0.0, o.max_speed_mps)
        err = np.angle(np.exp(1j * (heading - yaw)))
        w = np.clip(o.heading_gain * err, -o.max_turn_rate, o.max_turn_rate)
        data.ctrl[act_l] = (v - w * HALF_TRACK_M) / WHEEL_RADIUS_M
        data.ctrl[act_r] = (v + w * HALF_TRACK_M) / WHEEL_RADIUS_M
        planned += v_plan * dt_ctrl
        for _ in range(o.control_every):
            mujoco.mj_step(model, data)
        t += dt_ctrl
        paths.append(data.xpos[body, :2] / L)
        times.append(t)
    wall = time.perf_counter() - wall0
    pos = np.array(paths)
    end_all = pos[-1]
    invalid = []
    up = data.xmat[body, 8]
    for i, r in enumerate(names):
        if not np.all(np.isfinite(pos[:, i])):
            invalid.append(f"{r}: NaN")
        elif up[i] < 0.5:
            invalid.append(f"{r}: tipped over")
        elif not terrain.covers(end_all[i]):
            invalid.append(f"{r}: left the terrain")
    r0 = plan.radius
    ends = end_all[1:]
    e_a = convex_hull_area(ends) / (math.pi * r0 * r0)
    e_m = float(np.max(np.linalg.norm(ends - end_all[0], axis=1))) / r0
    return SwarmResult(E_a=e_a, E_m=e_m, goal_reached=bool(plan.goal_reached(end_all[0])),
                       end=end_all[0], particle_ends=ends, paths=pos, times=np.array(times),
                       invalid=invalid, time_scale=k, wall_s=wall,
                       simulated_s=o.settle_s + total)
