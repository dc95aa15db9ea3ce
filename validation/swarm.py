"""Swarm rollouts in MuJoCo: the nominal robot and n perturbed copies follow a plan using
only their own sensors (chassis tilt, heading, wheel encoders, clock).

Stepping. The scene holds the terrain and one robot; ``mujoco.batch.Batch`` runs one copy
per robot (robot 0 is the nominal), so robots never touch each other and are stepped on
``threads`` threads. The onboard controller runs every ``control_every`` physics steps,
on all robots at once in numpy; ``Batch.step(stage=mjSTAGE_VEL)`` leaves the sensors current
for it.

Time scale. Plans are slow (T-OPT's grid moves ~0.05 plan units per 50 s). A rollout runs
the plan ``time_scale`` times faster: segment k lasts duration_k / time_scale real seconds
and its speed is multiplied by time_scale; both describe the same path. The default puts the
plan's fastest segment start at ``target_speed_mps`` (0.15 m/s), well below the wheels'
limit (40 rad/s x 4 cm = 1.6 m/s), where agreement holds.

The onboard controller (:class:`validation.robot.OnboardController`) never reads a position.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from convnav.errors import InvalidParameterError, check_integer, check_number
from convnav.flat import min_slope
from convnav.hill import Hill
from convnav.plan import Plan
from convnav.simulate import ConvergenceLogs, circle_particles, convergence_ratios
from validation.imperfections import Corruption, Imperfections, perturbed_terrain
from validation.robot import ControllerGains, Filter, OnboardController, up_from_quat
from validation.scene import DROP_M, WHEEL_RADIUS_M, build_scene, robot_name
from validation.terrain import Terrain, TerrainScale, build_terrain, terrain_scale_for

# Called after every control step with (time [s], positions (n, 2) in plan units).
StepObserver = Callable[[float, NDArray[np.float64]], None]


MAX_ROBOTS = 1000  # robots besides the nominal; the default is 40
SPEED_RANGE_MPS = (0.01, 2.0)  # the robot's top wheel speed is 1.6 m/s
PAPER_SPEED_MPS = 0.15  # the plan's fastest segment on the paper terrain (agreement holds)
# On a DEM the paths are hundreds of metres to kilometres: 0.5 m/s, the fastest that leaves
# the controller's 0.8 m/s limit room to catch up on a 20 degree climb (at 1 m/s the robot
# falls behind its plan clock: measured 4.6 m short on an 18 m path)
DEM_SPEED_MPS = 0.5
# The tilt filter on a DEM. The first-order filter lags: 0.3 s at 0.5 m/s reads the slope
# 15 cm behind the robot, and where the slope's direction turns along the path the window
# means of the sensed direction's error match the lag's prediction (-0.14 against -0.12 deg,
# -0.16 against -0.17, ...: 2.3 km T-OPT m1 plan, 1.25 ms). The lag-free filter removes that
# error, but it does not move the end of that divergent plan (nominal end 762 m from the
# kinematic one against 771 m first-order, 1.25 ms, 3 + 1 robots): the plan's own
# divergence (kinematic log E_a +2.2) grows any error, so the simpler first-order filter,
# the paper terrain's, stays the default (docs/hills.md); Filter.LAG_FREE is an option.
DEM_FILTER = Filter.FIRST_ORDER
MAX_SETTLE_S = 60.0
# The onboard controller runs every 10 ms (100 Hz) whatever the physics time step;
# ``at_timestep`` keeps it there. 50 Hz control measured worse agreement (docs/physics.md).
CONTROL_PERIOD_S = 0.01
# The default physics step: 1.25 ms. The resolution floor falls with the step, since the
# sphere wheels' contacts with the heightfield's facets chatter less (docs/physics.md, "Lowering the
# floor"); 5 ms (``at_timestep(o, 0.005)``) runs ~3x faster and resolves less.
DEFAULT_TIMESTEP_S = 0.00125
FAST_TIMESTEP_S = 0.005  # the previous default: ~3x faster, its own (higher) floor


class Sensing(StrEnum):
    """Where the robots' slope comes from: their own tilt, or (a diagnostic) the truth."""

    ONBOARD = "onboard"
    EXACT = "exact"


@dataclass(frozen=True)
class SwarmOptions:
    """How a swarm rollout is run. ``settle_s``: time the robots rest, wheels held, before
    the plan starts. ``record_every``: control steps between stored path samples.
    ``sensing``: "onboard" (the robots estimate the slope from their own tilt, the only
    honest mode) or "exact", a diagnostic that gives every robot the analytic gradient at
    its true chassis position, so that a comparison can tell how much of a disagreement
    comes from slope sensing on the heightfield and how much from locomotion.
    ``target_speed_mps`` and ``scale`` left None are chosen for the hill (``for_hill``):
    0.15 m/s and the paper terrain's scale (10 m per plan unit across, 0.5 m up) on an
    abstract hill; on a DEM, its own metres (slopes as they are) and 0.5 m/s."""

    particles: int = 40
    timestep: float = DEFAULT_TIMESTEP_S
    control_every: int = round(CONTROL_PERIOD_S / DEFAULT_TIMESTEP_S)
    settle_s: float = 1.0
    target_speed_mps: float | None = None
    threads: int = 2
    record_every: int = 5
    gains: ControllerGains = field(default_factory=ControllerGains)
    scale: TerrainScale | None = None
    sensing: Sensing = Sensing.ONBOARD
    imperfections: Imperfections = field(default_factory=Imperfections)

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "sensing", Sensing(self.sensing))
        except ValueError:
            raise InvalidParameterError(
                f"sensing must be 'onboard' or 'exact', got {self.sensing!r}") from None
        check_integer("particles", self.particles, low=3, high=MAX_ROBOTS)
        check_integer("control_every", self.control_every, low=1, high=1000)
        check_integer("threads", self.threads, low=0, high=256)
        check_integer("record_every", self.record_every, low=1)
        check_number("timestep", self.timestep, low=0.0, strict=True)
        if self.timestep > 0.05:
            raise InvalidParameterError(f"`timestep` must be <= 0.05 s, got {self.timestep!r}")
        for name, low, high in (("target_speed_mps", *SPEED_RANGE_MPS),
                                ("settle_s", 0.0, MAX_SETTLE_S)):
            if getattr(self, name) is None:
                continue
            v = check_number(name, getattr(self, name), low=low)
            if v > high or (name == "target_speed_mps" and v < low):
                raise InvalidParameterError(f"`{name}` must be in [{low:g}, {high:g}], got {v!r}")
        if self.scale is not None and not isinstance(self.scale, TerrainScale):
            raise InvalidParameterError("`scale` must be a TerrainScale or None")
        if not isinstance(self.imperfections, Imperfections):
            raise InvalidParameterError("`imperfections` must be an Imperfections object")

    @property
    def speed(self) -> float:
        """The target speed [m/s] (the abstract hills' 0.15 when not chosen yet)."""
        return PAPER_SPEED_MPS if self.target_speed_mps is None else self.target_speed_mps

    @property
    def terrain(self) -> TerrainScale:
        """The terrain scale (the paper terrain's when not chosen yet)."""
        return self.scale if self.scale is not None else TerrainScale()

    def for_hill(self, hill: Hill) -> SwarmOptions:
        """These options with the speed, scale and tilt filter left None chosen for
        ``hill``: its own metres, DEM_SPEED_MPS and DEM_FILTER on a DEM
        (``terrain_scale_for``), else the paper's scale and speed and the first-order
        filter."""
        dem = getattr(hill, "plan_unit_m", None) is not None
        speed = self.target_speed_mps
        if speed is None:
            speed = DEM_SPEED_MPS if dem else PAPER_SPEED_MPS
        gains = self.gains
        if gains.filter is None:
            gains = replace(gains, filter=DEM_FILTER if dem else Filter.FIRST_ORDER)
        return replace(self, target_speed_mps=speed, gains=gains,
                       scale=self.scale if self.scale is not None else terrain_scale_for(hill))


def at_timestep(options: SwarmOptions, timestep: float) -> SwarmOptions:
    """``options`` with the physics step ``timestep`` [s] and the control period kept at
    CONTROL_PERIOD_S; the step must divide the period (e.g. 0.005, 0.0025, 0.00125)."""
    check_number("timestep", timestep, low=0.0, strict=True)
    n = round(CONTROL_PERIOD_S / timestep)
    if n < 1 or abs(n * timestep - CONTROL_PERIOD_S) > 1e-9:
        raise InvalidParameterError(
            f"`timestep` must divide the control period of {CONTROL_PERIOD_S:g} s, "
            f"got {timestep!r}")
    return replace(options, timestep=float(timestep), control_every=n)


@dataclass(frozen=True)
class SwarmResult(ConvergenceLogs):
    """Physics figures in plan units. ``paths`` (T, n + 1, 2) every ``record_every`` control
    steps, the last sample at the plan's end; robot 0 is the nominal. ``quats``
    (T, n + 1, 4) give the bodies' orientation at the same samples, ``heights_m``
    (T, n + 1) their chassis height. ``invalid`` names robots that tipped, left the terrain
    or went NaN, with the reason; a rollout with any is not valid. ``stopped``: the robots
    (0 the nominal) that sensed flat ground and stopped for good (``OnboardController``)."""

    E_a: float
    E_m: float
    goal_reached: bool
    end: NDArray[np.float64]
    particle_ends: NDArray[np.float64]
    paths: NDArray[np.float64]
    quats: NDArray[np.float64]
    heights_m: NDArray[np.float64]
    times: NDArray[np.float64]
    invalid: list[str]
    time_scale: float
    wall_s: float
    simulated_s: float
    radius: float
    stopped: tuple[int, ...] = ()

    @property
    def valid(self) -> bool:
        """True when no robot tipped, left the terrain or went NaN."""
        return not self.invalid

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds (settling included) per wall-clock second."""
        return self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf



def default_time_scale(plan: Plan, hill: Hill, options: SwarmOptions,
                       boundaries: NDArray[np.float64] | None = None) -> float:
    """The speed-up that puts the plan's fastest segment start at the target speed.
    ``boundaries`` (K + 1, 2): the executed segment starts, when a simulation already has
    them (else the plan is simulated with 3 particles here)."""
    from convnav.controller import speed
    from convnav.simulate import simulate

    b = (simulate(plan, hill, particles=3).boundaries if boundaries is None
         else np.asarray(boundaries))[:-1]
    s = plan.segments
    fastest = float(np.max(speed(hill, b, s.p, s.alpha))) * options.terrain.horizontal_m
    return options.speed / fastest if fastest > 0 else 1.0


def swarm_starts(plan: Plan, particles: int) -> NDArray[np.float64]:
    """The nominal start, then ``particles`` points on the circle of the plan's radius."""
    start = np.asarray(plan.start, dtype=float)
    return np.vstack([start[None], circle_particles(start, plan.radius, particles)])


def _place(batch: Any, terrain: Terrain, starts: NDArray[np.float64], yaw: float) -> None:
    import mujoco

    qpos = batch.bind("qpos")
    qpos[:, 0:2] = terrain.to_world(starts)
    qpos[:, 2] = terrain.surface_m(starts) + WHEEL_RADIUS_M + DROP_M
    qpos[:, 3:7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    qpos[:, 7:] = 0.0
    batch.bind("qvel")[:] = 0.0
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)


def _swarm_batch(plan: Plan, hill: Hill, o: SwarmOptions, terrain: Terrain) -> tuple[
        Any, Any, NDArray[np.float64]]:
    """The scene (one robot template), a Batch of n + 1 copies placed at the starts, facing
    the first segment's heading, and the starts; refuses starts off the terrain."""
    import mujoco.batch

    starts = swarm_starts(plan, o.particles)
    g0 = hill.gradient(np.asarray(plan.start))
    yaw0 = math.atan2(g0[1], g0[0]) + float(plan.segments.theta[0])
    bad = ~terrain.covers(starts)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InvalidParameterError(f"start: robot {robot_name(i)} at {starts[i].tolist()} "
                                    f"lies off the terrain")
    model = build_scene(terrain, starts[:1], [yaw0], o.timestep)
    if o.imperfections.friction is not None:  # wheels and terrain: MuJoCo takes the max
        for g in ("terrain", f"{robot_name(0)}_wheel_l", f"{robot_name(0)}_wheel_r"):
            model.geom_friction[_geom(model, g), 0] = o.imperfections.friction
    batch = mujoco.batch.Batch(model, starts.shape[0], nthread=o.threads, persistent=True)
    _place(batch, terrain, starts, yaw0)
    return model, batch, starts


def _geom(model: Any, name: str) -> int:
    """The id of geom ``name``, or of the first geom of body ``name``."""
    import mujoco

    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    return gid if gid >= 0 else int(model.body_geomadr[model.body(name).id])


def raw_stepping_realtime(plan: Plan, hill: Hill, options: SwarmOptions, seconds: float,
                          terrain: Terrain | None = None) -> tuple[float, float]:
    """The speed limit of a rollout: the same scene and threads stepped by one
    ``Batch.step`` call of ``seconds`` of simulated time, no controller (the wheels held at
    the target speed). Returns (real-time factor, microseconds per robot-step)."""
    import mujoco

    options = options.for_hill(hill)
    terrain = terrain or build_terrain(hill, options.terrain)
    _, batch, starts = _swarm_batch(plan, hill, options, terrain)
    nstep = max(round(seconds / options.timestep), 1)
    batch.bind("ctrl")[:] = options.speed / WHEEL_RADIUS_M
    t = time.perf_counter()
    batch.step(nstep=nstep, stage=mujoco.mjtStage.mjSTAGE_VEL)
    wall = time.perf_counter() - t
    return nstep * options.timestep / wall, 1e6 * wall / (nstep * starts.shape[0])


def rollout(plan: Plan, hill: Hill | None = None, options: SwarmOptions | None = None,
            terrain: Terrain | None = None, time_scale: float | None = None,
            observer: StepObserver | None = None) -> SwarmResult:
    """Run the swarm through the plan in MuJoCo and measure E_a, E_m in plan units."""
    import mujoco
    import mujoco.batch

    hill = hill or plan.build_hill()
    o = (options or SwarmOptions()).for_hill(hill)
    terrain = perturbed_terrain(terrain or build_terrain(hill, o.terrain), o.imperfections)
    k = time_scale if time_scale is not None else default_time_scale(plan, hill, o)
    check_number("time_scale", k, low=0.0, strict=True)
    model, batch, starts = _swarm_batch(plan, hill, o, terrain)
    n = starts.shape[0]
    name = robot_name(0)
    adr = {s: int(model.sensor_adr[model.sensor(f"{name}_{s}").id])
           for s in ("acc", "quat", "enc_l", "enc_r")}
    body = model.body(name).id
    ctrl, sensors = batch.bind("ctrl"), batch.bind("sensordata")
    xpos, xquat = batch.bind("xpos"), batch.bind("xquat")
    L = o.terrain.horizontal_m
    dt_ctrl = o.timestep * o.control_every
    seg = plan.segments
    ends_real = np.cumsum(seg.duration) / k
    total = float(ends_real[-1])
    stage = mujoco.mjtStage.mjSTAGE_VEL
    wall0 = time.perf_counter()
    ctrl[:] = 0.0
    batch.step(nstep=max(round(o.settle_s / o.timestep), 1), stage=stage)

    imperfect = Corruption(o.imperfections, n, dt_ctrl)

    def read() -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """What each robot senses: orientation, accelerometer, mean wheel angle (through
        its imperfections, which at zero pass the readings on untouched)."""
        quat, acc = imperfect.sense(sensors[:, adr["quat"]:adr["quat"] + 4],
                                    sensors[:, adr["acc"]:adr["acc"] + 3])
        left, right = imperfect.encoders(sensors[:, adr["enc_l"]], sensors[:, adr["enc_r"]])
        return quat, acc, 0.5 * (left + right)

    robot = OnboardController(o.gains, o.terrain, dt_ctrl, *read(),
                              flat_slope=min_slope(hill) if getattr(hill, "has_flat_ground",
                                                                    True) else 0.0)
    paths, quats, heights, times = [], [], [], []

    def sample(t: float) -> None:
        paths.append(xpos[:, body, :2] / L)
        quats.append(xquat[:, body].copy())
        heights.append(xpos[:, body, 2].copy())
        times.append(t)

    sample(0.0)
    steps = max(math.ceil(total / dt_ctrl - 1e-9), 1)
    # Per control step, the segment in force and the one steered for: turning takes time
    # the kinematic model does not spend, so the heading leads by heading_lead_s to make
    # the heading error integrate to ~0.
    t_ctrl = np.arange(steps) * dt_ctrl
    last = len(seg) - 1
    kseg = np.minimum(np.searchsorted(ends_real, t_ctrl, side="right"), last)
    klead = np.minimum(np.searchsorted(ends_real, t_ctrl + o.gains.heading_lead_s,
                                       side="right"), last)
    theta_of = seg.theta[klead].tolist()
    p_of = seg.p[kseg].tolist()
    alpha_of = (seg.alpha[kseg] * k).tolist()
    tipped = np.zeros(n, dtype=bool)
    failed: dict[int, str] = {}
    alive: NDArray[np.int_] | None = None  # None: all robots

    def advance(nstep: int) -> None:
        nonlocal alive
        try:
            batch.step(alive, nstep=nstep, stage=stage)
        except mujoco.batch.SimulationError as exc:
            for j in exc.ids:
                failed[int(j)] = batch.error(int(j)) or str(exc)
            alive = np.array([j for j in range(n) if j not in failed], dtype=int)

    for i in range(steps):
        exact = hill.gradient(xpos[:, body, :2] / L) if o.sensing is Sensing.EXACT else None
        wl, wr = robot.command(*read(), theta_of[i], p_of[i], alpha_of[i], gradient=exact)
        ctrl[:, 0], ctrl[:, 1] = imperfect.wheel_commands(wl, wr)
        advance(o.control_every)
        if observer is not None:
            observer((i + 1) * dt_ctrl, xpos[:, body, :2] / L)
        if (i + 1) % o.record_every == 0 or i + 1 == steps:
            sample((i + 1) * dt_ctrl)
            # Checked at every sample (record_every control steps): a robot that tips
            # stays tipped.
            tipped |= up_from_quat(xquat[:, body])[:, 2] < 0.5
    wall = time.perf_counter() - wall0
    pos = np.array(paths)
    invalid = []
    for j in range(n):
        if j in failed:
            invalid.append(f"{robot_name(j)}: simulation error: {failed[j]}")
        elif not np.all(np.isfinite(pos[:, j])):
            invalid.append(f"{robot_name(j)}: NaN state")
        elif tipped[j]:
            invalid.append(f"{robot_name(j)}: tipped over")
        elif not np.all(terrain.covers(pos[:, j])):
            invalid.append(f"{robot_name(j)}: left the terrain")
    end_all = pos[-1]
    e_a, e_m = convergence_ratios(end_all[0], end_all[1:], plan.radius)
    return SwarmResult(E_a=e_a, E_m=e_m, goal_reached=bool(plan.goal_reached(end_all[0])),
                       end=end_all[0].copy(), particle_ends=end_all[1:].copy(), paths=pos,
                       quats=np.array(quats), heights_m=np.array(heights),
                       times=np.array(times), invalid=invalid, time_scale=k, wall_s=wall,
                       simulated_s=o.settle_s + steps * dt_ctrl, radius=plan.radius,
                       stopped=tuple(np.flatnonzero(robot.stopped).tolist()))
