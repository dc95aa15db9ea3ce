"""rerun recordings (.rrd) of a plan's kinematic simulation and, optionally, its physics swarm.

Recording is an observer: it reads the results that ``convnav.simulate`` and
``validation.swarm`` return (their stored paths and orientations), and neither simulator
imports rerun. rerun-sdk is imported here only, when a recording is asked for.

Space: the 3-D view is in plan units, x and y as in the plan and the height drawn as
h S / L (the physics world shrunk by L), so the hill looks as the robots see it.

Entity tree:

| path | what |
|---|---|
| world/terrain | the hill as a mesh, coloured by height (or by Gaussian curvature sign) |
| world/gradient | grad h arrows on a coarse grid |
| world/goal | the goal square |
| world/plan | the planned path (the plan's waypoints, else the kinematic nominal path) |
| world/kinematic/{nominal,particles,hull} | the kinematic simulation over time |
| world/physics/{nominal,particles,hull} | the physics swarm over time |
| world/physics/robots | the robots' bodies as boxes, with their orientation |
| plots/log_area_ratio/{kinematic,physics} | running log of hull area / (pi r^2) |
| plots/log_max_distance/{kinematic,physics} | running log of max particle distance / r |
| plots/D_a, plots/D_m, plots/p | the plan's divergences at each segment start, and p |
| notes | a markdown note: the plan's source, its parameters and the final figures |

Timelines: ``sim_time`` (plan seconds; physics time is mapped back through its time scale)
and ``segment`` (the plan segment index).
"""

from __future__ import annotations

import math
import uuid
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from convnav.atomic import check_output_file
from convnav.errors import InvalidParameterError
from convnav.geometry import convex_hull, polygon_area
from convnav.hill import Hill, curvature_sign
from convnav.plan import Plan
from convnav.simulate import SimulationResult

APPLICATION_ID = "convnav"
MAX_FRAMES = 400  # time samples per trajectory stream; enough to scrub smoothly
TERRAIN_STEP = 0.04  # plan units between mesh vertices
CHASSIS_HALF_M = (0.075, 0.05, 0.02)


def check_record_path(path: str | Path) -> Path:
    """Refuse a recording path before any work is done: it must end in .rrd, its folder
    must exist or be creatable, and rerun-sdk must be importable."""
    _rerun()
    p = Path(path)
    if p.suffix != ".rrd":
        raise InvalidParameterError(f"--record: the recording must be a .rrd file, got {p}")
    check_output_file(p, "--record")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidParameterError(f"--record: cannot create {p.parent}: {exc}") from None
    return p


def _rerun() -> Any:
    try:
        import rerun
    except ImportError:
        raise InvalidParameterError(
            "--record: rerun-sdk is not installed (pip install 'rerun-sdk>=0.41,<0.42')"
        ) from None
    return rerun


def _frames(n: int) -> NDArray[np.int_]:
    """At most MAX_FRAMES indices into n samples, always including the last."""
    if n <= MAX_FRAMES:
        return np.arange(n)
    return np.unique(np.append(np.linspace(0, n - 1, MAX_FRAMES).round().astype(int), n - 1))


def _ratios(nominal: NDArray[np.float64], particles: NDArray[np.float64],
            r: float, hull: NDArray[np.float64]) -> tuple[float, float]:
    """Log area ratio and log max-distance ratio of one frame, the hull as E_a's."""
    area = polygon_area(hull) / (math.pi * r * r)
    dist = float(np.max(np.linalg.norm(particles - nominal, axis=-1))) / r
    return (math.log(area) if area > 0 else -math.inf, math.log(dist) if dist > 0 else -math.inf)


class _Scene:
    def __init__(self, rr: Any, rec: Any, hill: Hill, plan: Plan, exaggeration: float):
        self.rr, self.rec, self.hill, self.plan, self.z = rr, rec, hill, plan, exaggeration

    def lift(self, q: NDArray[np.float64], dz: float = 0.004) -> NDArray[np.float64]:
        q = np.asarray(q, dtype=float)
        return np.concatenate([q, (self.hill.height(q) * self.z + dz)[..., None]], axis=-1)

    def static(self, curvature: bool) -> None:
        rr, rec, hill, plan = self.rr, self.rec, self.hill, self.plan
        d = hill.domain
        xs = np.arange(d.x_min, d.x_max + 1e-9, TERRAIN_STEP)
        ys = np.arange(d.y_min, d.y_max + 1e-9, TERRAIN_STEP)
        gx, gy = np.meshgrid(xs, ys)
        q = np.stack([gx, gy], axis=-1).reshape(-1, 2)
        h = hill.height(q)
        verts = np.c_[q, h * self.z]
        ny, nx = gy.shape
        i = np.arange(ny - 1)[:, None] * nx + np.arange(nx - 1)[None, :]
        i = i.ravel()
        tris = np.concatenate([np.c_[i, i + 1, i + nx + 1], np.c_[i, i + nx + 1, i + nx]])
        if curvature:
            sign = curvature_sign(hill, q)
            colors = np.where(sign[:, None] > 0, [[200, 80, 60]], [[60, 110, 200]])
            colors = np.where(sign[:, None] == 0, [[180, 180, 180]], colors)
        else:
            t = (h - h.min()) / max(float(np.ptp(h)), 1e-12)
            colors = np.c_[40 + 200 * t, 90 + 120 * t, 60 + 40 * (1 - t)]
        rec.log("world/terrain", rr.Mesh3D(vertex_positions=verts, triangle_indices=tris,
                                           vertex_colors=colors.astype(np.uint8)), static=True)
        ca = np.stack(np.meshgrid(np.linspace(d.x_min, d.x_max, 17),
                                  np.linspace(d.y_min, d.y_max, 11)), -1).reshape(-1, 2)
        g = hill.gradient(ca)
        g = 0.08 * g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
        rec.log("world/gradient", rr.Arrows3D(origins=self.lift(ca, 0.01),
                                              vectors=np.c_[g, np.zeros(len(g))],
                                              colors=[230, 230, 230]), static=True)
        c, w = np.asarray(plan.goal), plan.goal_half_width
        sq = c + w * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]])
        rec.log("world/goal", rr.LineStrips3D([self.lift(sq, 0.01)], colors=[[255, 210, 0]],
                                              radii=0.004), static=True)

    def cloud(self, root: str, t: float, nominal: NDArray[np.float64],
              particles: NDArray[np.float64], color: list[int]) -> NDArray[np.float64]:
        """Log one frame of a cloud; returns its convex hull."""
        rr, rec = self.rr, self.rec
        rgb = np.array([color], dtype=np.uint8)
        hull = convex_hull(particles)
        ring = np.vstack([hull, hull[:1]])
        rec.set_time("sim_time", duration=t)
        rec.log(f"{root}/nominal", rr.Points3D(self.lift(nominal[None]), radii=0.008,
                                               colors=rgb))
        rec.log(f"{root}/particles", rr.Points3D(self.lift(particles), radii=0.003,
                                                 colors=rgb))
        rec.log(f"{root}/hull", rr.LineStrips3D([self.lift(ring)], radii=0.0015, colors=rgb))
        return hull


def _series(rr: Any, rec: Any, entity: str, times: list[float], segments: list[int],
            values: list[float]) -> None:
    """One time series in one call (send_columns), on both timelines."""
    rec.send_columns(entity,
                     indexes=[rr.TimeColumn("sim_time", duration=np.asarray(times, float)),
                              rr.TimeColumn("segment", sequence=np.asarray(segments, int))],
                     columns=rr.Scalars.columns(scalars=np.asarray(values, float)))


def _segment_index(plan: Plan, t: float) -> int:
    ends = np.cumsum(plan.segments.duration)
    return min(int(np.searchsorted(ends, t, side="right")), len(ends) - 1)


def _note(plan: Plan, kin: SimulationResult, phys: Any, extra: dict[str, Any]) -> str:
    s = plan.segments
    lines = [
        "# convnav recording",
        "",
        f"- plan: method `{plan.method or 'unknown'}`, {len(s)} segments, "
        f"{float(np.sum(s.duration)):.1f} s of plan time",
        f"- hill: `{dict(plan.hill)}`" if len(str(dict(plan.hill))) < 200
        else f"- hill: kind `{plan.hill.get('kind')}`",
        f"- start {list(plan.start)}, goal {list(plan.goal)}, goal half width "
        f"{plan.goal_half_width}, uncertainty radius {plan.radius}",
        f"- p in [{float(s.p.min()):.3g}, {float(s.p.max()):.3g}]",
    ]
    lines += [f"- {k}: {v}" for k, v in extra.items()]
    lines += ["", "| | log E_a | log E_m | goal reached |", "|---|---|---|---|",
              f"| kinematic | {kin.log_E_a:+.4f} | {kin.log_E_m:+.4f} | {kin.goal_reached} |"]
    if phys is not None:
        lines.append(f"| physics | {phys.log_E_a:+.4f} | {phys.log_E_m:+.4f} | "
                     f"{phys.goal_reached} |")
        lines += ["", f"physics: time scale {phys.time_scale:.4g}, "
                  f"{phys.realtime_factor:.1f}x real time, invalid robots: "
                  f"{', '.join(phys.invalid) or 'none'}"]
    return "\n".join(lines)


def record(path: str | Path, plan: Plan, hill: Hill, kinematic: SimulationResult,
           physics: Any = None, *, curvature: bool = False, vertical_m: float = 0.5,
           horizontal_m: float = 10.0, extra: dict[str, Any] | None = None) -> Path:
    """Write the recording. ``kinematic`` must carry trajectories (``keep_trajectories``);
    ``physics`` is a :class:`validation.swarm.SwarmResult` or None (kinematic only)."""
    from convnav.divergence import divergence_heading

    if kinematic.trajectories is None:
        raise InvalidParameterError("record: the kinematic result has no trajectories; "
                                    "simulate with keep_trajectories=True")
    out = check_record_path(path)
    rr = _rerun()
    import rerun.blueprint as rrb

    rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))
    plots = rrb.Vertical(
        rrb.TimeSeriesView(origin="/plots/log_area_ratio", name="log area ratio"),
        rrb.TimeSeriesView(origin="/plots/log_max_distance", name="log max-distance ratio"),
        rrb.TimeSeriesView(origin="/plots", contents=["/plots/D_a", "/plots/D_m"],
                           name="D_a, D_m per segment"),
        rrb.TimeSeriesView(origin="/plots/p", name="p per segment"),
    )
    blueprint = rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(rrb.Spatial3DView(origin="/world", name="hill"),
                                    rrb.TextDocumentView(origin="/notes", name="notes"),
                                    row_shares=[4, 1]),
                       plots, column_shares=[3, 2]),
        collapse_panels=True)
    tmp = out.with_name(f".{out.name}.{uuid.uuid4().hex}.tmp")
    rec.save(tmp, default_blueprint=blueprint)
    scene = _Scene(rr, rec, hill, plan, vertical_m / horizontal_m)
    scene.static(curvature)

    s = plan.segments
    ends = np.concatenate([[0.0], np.cumsum(s.duration)])
    starts_q = kinematic.boundaries[:-1]
    div = divergence_heading(hill, starts_q, s.theta, s.p, s.alpha)
    seg_t, seg_k = list(ends[:-1]), list(range(len(s)))
    _series(rr, rec, "plots/D_a", seg_t, seg_k, list(div.average))
    _series(rr, rec, "plots/D_m", seg_t, seg_k, list(div.maximum))
    _series(rr, rec, "plots/p", seg_t, seg_k, list(s.p))
    path_q = plan.waypoints if plan.waypoints is not None else kinematic.trajectories.nominal
    rec.log("world/plan", rr.LineStrips3D([scene.lift(np.asarray(path_q), 0.006)],
                                          colors=[[255, 255, 255]], radii=0.003), static=True)

    tr = kinematic.trajectories
    r = plan.radius
    ts: list[float] = []
    ks: list[int] = []
    las: list[float] = []
    lms: list[float] = []
    for i in _frames(len(tr.time)):
        t = float(tr.time[i])
        rec.set_time("segment", sequence=int(tr.segment[i]))
        hull = scene.cloud("world/kinematic", t, tr.nominal[i], tr.particles[i],
                           [90, 200, 255])
        la, lm = _ratios(tr.nominal[i], tr.particles[i], r, hull)
        ts.append(t)
        ks.append(int(tr.segment[i]))
        las.append(la)
        lms.append(lm)
    # The final state exactly as reported.
    t_end = float(ends[-1])
    rec.set_time("segment", sequence=len(s) - 1)
    scene.cloud("world/kinematic", t_end, kinematic.end, kinematic.particle_ends,
                [90, 200, 255])
    ts.append(t_end)
    ks.append(len(s) - 1)
    las.append(kinematic.log_E_a)
    lms.append(kinematic.log_E_m)
    _series(rr, rec, "plots/log_area_ratio/kinematic", ts, ks, las)
    _series(rr, rec, "plots/log_max_distance/kinematic", ts, ks, lms)

    if physics is not None:
        half = np.array(CHASSIS_HALF_M) / horizontal_m * np.array([1, 1, 1])
        frames = _frames(len(physics.times))
        ts, ks, las, lms = [], [], [], []
        for i in frames:
            t = float(physics.times[i]) * physics.time_scale
            rec.set_time("segment", sequence=_segment_index(plan, t))
            pos = physics.paths[i]
            hull = scene.cloud("world/physics", t, pos[0], pos[1:], [255, 120, 60])
            centers = np.c_[pos, physics.heights_m[i] / horizontal_m]
            wxyz = physics.quats[i]
            rec.log("world/physics/robots",
                    rr.Boxes3D(centers=centers, half_sizes=np.broadcast_to(half, centers.shape),
                               quaternions=wxyz[:, [1, 2, 3, 0]],
                               colors=np.array([[255, 120, 60]], dtype=np.uint8),
                               fill_mode="solid"))
            la, lm = _ratios(pos[0], pos[1:], r, hull)
            ts.append(t)
            ks.append(_segment_index(plan, t))
            las.append(la)
            lms.append(lm)
        _series(rr, rec, "plots/log_area_ratio/physics", ts, ks, las)
        _series(rr, rec, "plots/log_max_distance/physics", ts, ks, lms)
    rec.reset_time()
    rec.log("notes", rr.TextDocument(_note(plan, kinematic, physics, extra or {}),
                                     media_type=rr.MediaType.MARKDOWN), static=True)
    rec.flush()
    rec.disconnect()
    del rec
    tmp.replace(out)
    return out


def record_comparison(cmp: Any, hill: Hill, path: str | Path, *,
                      curvature: bool = False) -> Path:
    """Record a :class:`validation.compare.Comparison`."""
    scale = cmp.options.terrain
    return record(path, cmp.plan, hill, cmp.kinematic, cmp.physics, curvature=curvature,
                  vertical_m=scale.vertical_m, horizontal_m=scale.horizontal_m,
                  extra={"delta log E_a": f"{cmp.delta_log_E_a:+.4f}",
                         "delta log E_m": f"{cmp.delta_log_E_m:+.4f}",
                         "nominal end difference": f"{cmp.nominal_end_difference:.4g}"})
