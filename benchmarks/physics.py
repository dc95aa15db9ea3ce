"""Benchmark: physics (MuJoCo swarm) against kinematic (convnav.simulate) convergence.

Agreement. A validation set of plans on the paper hill: for each of ``--pairs`` seeded
start/goal pairs (``random_pairs(hill, n, seed)``), the straight line, T-OPT m2 and m8 (p in
[0, 2], which sit at its bounds over long stretches), T-OPT m9 (p = 1), B-RRT m3 and CR-RRT
m10. Each plan runs kinematically and in physics (40 particles), and again in physics with
the settle time perturbed (1.0 s -> ``--settle2`` s), which changes every robot's resting
state and so separates run-to-run noise from systematic error. Prints the distribution of
|delta log E_a| and |delta log E_m| (median, 95th percentile, max) and every plan's row.

Diagnosis (skip with ``--no-exact``): each plan runs a third time in physics with
``SwarmOptions(sensing="exact")``, the robots given the analytic gradient at their true
positions instead of their tilt. What remains of the disagreement then is locomotion
(wheels, contacts, turning, speed tracking); what disappears was slope sensing on the
heightfield.

Speed. The 41-robot swarm (``validation.swarm.rollout``: one ``mujoco.batch.Batch`` copy per
robot, ``--threads`` threads, control every 10 ms) against raw stepping of the same scene
(one ``Batch.step`` call, no controller) and a baseline run side by side in the same
process: all 41 robots in one MjModel, stepped by ``mj_step`` with the same numpy
controller every 10 ms. Prints real-time factors and their ratios, at the physics step
``--timestep`` (1.25 ms by default) and, for what that step costs, at 5 ms.

    .venv/bin/python benchmarks/physics.py [--pairs 4] [--seed 7] [--speed-only]
        [--timestep 0.00125] [--out F]
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace

import numpy as np

from convnav.hill import PaperHill
from convnav.methods import plan_method
from convnav.plan import Plan
from convnav.topt import Topt
from convnav.trials import random_pairs
from validation.compare import compare
from validation.robot import OnboardController
from validation.scene import build_scene, robot_name
from validation.swarm import (
    DEFAULT_TIMESTEP_S,
    FAST_TIMESTEP_S,
    Sensing,
    SwarmOptions,
    at_timestep,
    default_time_scale,
    raw_stepping_realtime,
    rollout,
    swarm_starts,
)
from validation.terrain import build_terrain
from validation.verdict import resolution_for

METHODS = ("straight", "m2", "m8", "m9", "m3", "m10")


def validation_set(hill: PaperHill, pairs: int, seed: int,
                   methods: tuple[str, ...] = METHODS) -> list[tuple[str, Plan]]:
    topt = Topt(hill)
    out = []
    for i, (s, g) in enumerate(random_pairs(hill, pairs, seed)):
        for m in methods:
            res = plan_method(m, hill, s, g, seed=i, topt=topt)
            if res.plan is not None:
                out.append((f"pair{i}-{m}", res.plan))
    return out


def single_model_realtime(plan: Plan, hill: PaperHill, seconds: float,
                          o: SwarmOptions) -> float:
    """Baseline: every robot in one model, mj_step, the same controller every 10 ms."""
    import mujoco

    terrain = build_terrain(hill, o.terrain)
    starts = swarm_starts(plan, o.particles)
    g0 = hill.gradient(np.asarray(plan.start))
    yaw0 = math.atan2(g0[1], g0[0]) + float(plan.segments.theta[0])
    model = build_scene(terrain, starts, np.full(len(starts), yaw0), o.timestep)
    data = mujoco.MjData(model)
    names = [robot_name(i) for i in range(len(starts))]

    def adr(s: str) -> np.ndarray:
        return np.array([model.sensor_adr[model.sensor(f"{r}_{s}").id] for r in names])

    a_acc, a_quat, a_l, a_r = adr("acc"), adr("quat"), adr("enc_l"), adr("enc_r")
    act_l = np.array([model.actuator(f"{r}_wheel_l").id for r in names])
    act_r = np.array([model.actuator(f"{r}_wheel_r").id for r in names])
    sd = data.sensordata
    k = default_time_scale(plan, hill, o)
    robot = OnboardController(o.gains, o.terrain, o.timestep * o.control_every,
                              sd[a_quat[:, None] + np.arange(4)],
                              sd[a_acc[:, None] + np.arange(3)], 0.5 * (sd[a_l] + sd[a_r]))
    seg = plan.segments
    steps = round(seconds / (o.timestep * o.control_every))
    t0 = time.perf_counter()
    for _ in range(steps):
        wl, wr = robot.command(sd[a_quat[:, None] + np.arange(4)],
                               sd[a_acc[:, None] + np.arange(3)], 0.5 * (sd[a_l] + sd[a_r]),
                               float(seg.theta[0]), float(seg.p[0]), float(seg.alpha[0]) * k)
        data.ctrl[act_l], data.ctrl[act_r] = wl, wr
        for _ in range(o.control_every):
            mujoco.mj_step(model, data)
    return steps * o.timestep * o.control_every / (time.perf_counter() - t0)


def speed(hill: PaperHill, options: SwarmOptions, lines: list[str]) -> None:
    """Rollout against raw stepping of the same scene (the limit) and one MjModel stepped
    by mj_step (the old baseline), side by side, median of 3."""
    from convnav.planners.shortest import straight_line_plan

    plan = straight_line_plan(hill, (-1.5, 0.3), (-0.5, 1.0))
    o = replace(options, settle_s=0.5)
    k = default_time_scale(plan, hill, o)
    terrain = build_terrain(hill, o.terrain)
    batch_rt, raw_rt, base_rt, roll_us, raw_us = [], [], [], [], []
    for _ in range(3):
        res = rollout(plan, hill, o, terrain=terrain, time_scale=k)
        batch_rt.append(res.realtime_factor)
        steps = res.simulated_s / o.timestep
        roll_us.append(1e6 * res.wall_s / (steps * (o.particles + 1)))
        rt, us = raw_stepping_realtime(plan, hill, o, res.simulated_s - o.settle_s, terrain)
        raw_rt.append(rt)
        raw_us.append(us)
        base_rt.append(single_model_realtime(plan, hill, 10.0, o))
    b, r, s = (float(np.median(v)) for v in (batch_rt, raw_rt, base_rt))
    lines.append(f"speed, 41 robots, median of 3, {o.timestep * 1e3:g} ms steps: rollout "
                 f"(Batch, {o.threads} threads, control every {o.control_every} steps) "
                 f"{b:.1f}x real time, "
                 f"{float(np.median(roll_us)):.1f} us per robot-step; raw stepping of the "
                 f"same scene (one Batch.step call, no controller) {r:.1f}x, "
                 f"{float(np.median(raw_us)):.1f} us per robot-step; rollout / raw "
                 f"{b / r:.2f} (target >= 0.8); one model + mj_step {s:.1f}x "
                 f"(rollout / mj_step {b / s:.2f}); {res.simulated_s:.0f} s simulated")
    print(lines[-1], flush=True)


def q(a: np.ndarray, f: float) -> float:
    return float(np.quantile(a, f))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=4)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--settle2", type=float, default=1.37)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--timestep", type=float, default=DEFAULT_TIMESTEP_S,
                    help="physics step [s]; the control period stays 10 ms")
    ap.add_argument("--speed-only", action="store_true")
    ap.add_argument("--no-exact", action="store_true",
                    help="skip the exact-slope diagnostic rollout")
    ap.add_argument("--no-rerun", action="store_true",
                    help="skip the second rollout with the settle time perturbed")
    ap.add_argument("--methods", default=",".join(METHODS),
                    help=f"methods of the validation set ({','.join(METHODS)})")
    ap.add_argument("--out", default=None, help="also write the printed lines here")
    args = ap.parse_args()
    hill = PaperHill()
    lines: list[str] = []
    base = at_timestep(SwarmOptions(threads=args.threads), args.timestep)
    speed(hill, base, lines)
    if base.timestep != FAST_TIMESTEP_S:
        speed(hill, at_timestep(base, FAST_TIMESTEP_S), lines)
    if not args.speed_only:
        methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
        plans = validation_set(hill, args.pairs, args.seed, methods)
        terrain = build_terrain(hill)
        resolution = resolution_for(base)
        lines.append(f"resolution floor: log E_a {resolution.log_E_a} ({resolution.source})")
        print(lines[-1], flush=True)
        verdicts: dict[str, list[str]] = {}
        print(f"{len(plans)} plans; per plan: kinematic log E_a, log E_m; physics minus "
              f"kinematic (settle 1.0 s | {args.settle2} s | exact slope, 1.0 s); nominal "
              f"end difference")
        rows = []
        for name, plan in plans:
            a = compare(plan, hill, base, terrain,
                        resolution=resolution)
            b = None if args.no_rerun else compare(
                plan, hill, replace(base, settle_s=args.settle2), terrain,
                resolution=resolution)
            y = (math.nan, math.nan) if b is None else (b.delta_log_E_a, b.delta_log_E_m)
            verdicts.setdefault(name.split("-")[1], []).append(a.verdict.value)
            x = math.nan, math.nan
            if not args.no_exact:
                e = compare(plan, hill, replace(base, sensing=Sensing.EXACT), terrain)
                x = e.delta_log_E_a, e.delta_log_E_m
            rows.append((a.delta_log_E_a, a.delta_log_E_m, *y, a.kinematic.log_E_a, *x))
            lines.append(
                f"{name:16} kin {a.kinematic.log_E_a:+7.3f} {a.kinematic.log_E_m:+7.3f} | "
                f"dEa {a.delta_log_E_a:+.3f} {y[0]:+.3f} {x[0]:+.3f} | dEm "
                f"{a.delta_log_E_m:+.3f} {y[1]:+.3f} {x[1]:+.3f} | end "
                f"{a.nominal_end_difference:.4f} | {a.physics.simulated_s:5.0f} s sim "
                f"{a.physics.realtime_factor:4.1f}x | invalid {len(a.physics.invalid)} | "
                f"{a.verdict.value}")
            print(lines[-1], flush=True)
        for m, vs in verdicts.items():
            lines.append(f"verdicts {m}: " + ", ".join(
                f"{v} {vs.count(v)}" for v in ("agrees", "below_resolution", "disagrees")))
            print(lines[-1], flush=True)
        table = np.array(rows)
        r, kin, exact = np.abs(table[:, :4]), table[:, 4], np.abs(table[:, 5:7])
        # The settle-time rerun is a second realization of the robots' own scatter; without
        # it (--no-rerun) every figure below is over the one rollout per plan.
        settles = [(base.settle_s, 0)] + ([] if args.no_rerun else [(args.settle2, 2)])
        topt = np.array([n.split("-")[1] in ("m2", "m8", "m9") for n, _ in plans])
        for settle, col in settles if topt.any() else []:
            d, dm = r[topt, col], r[topt, col + 1]
            lines.append(f"T-OPT plans (m2, m8, m9), {int(topt.sum())}, settle {settle:g} s: "
                         f"|delta log E_a| median {np.median(d):.3f} (target <= 0.10), p95 "
                         f"{q(d, 0.95):.3f} (target <= 0.5), max {d.max():.3f}; |delta log "
                         f"E_m| median {np.median(dm):.3f} (target <= 0.05)")
            print(lines[-1], flush=True)
        runs = f"{len(rows)} plans x {len(settles)} settle time{'s' * (len(settles) > 1)}"
        for label, col in (("log E_a", 0), ("log E_m", 1)):
            both = np.concatenate([r[:, col + c] for _, c in settles])
            nz = np.abs(table[:, col] - table[:, col + 2])  # NaN under --no-rerun
            spread = "" if args.no_rerun else (
                f"; run-to-run |difference| median {np.median(nz):.3f}, max {nz.max():.3f}")
            lines.append(f"|delta {label}| over {runs}: median {np.median(both):.3f}, p95 "
                         f"{q(both, 0.95):.3f}, max {both.max():.3f}{spread}")
            print(lines[-1], flush=True)
        for lo, hi in ((-4.0, math.inf), (-6.0, -4.0), (-math.inf, -6.0)):
            sel = (kin > lo) & (kin <= hi)
            if sel.any():
                both = np.concatenate([r[sel, c] for _, c in settles])
                ex = "" if args.no_exact else (
                    f"; exact slope: median {np.median(exact[sel, 0]):.3f}, max "
                    f"{exact[sel, 0].max():.3f}")
                lines.append(f"  |delta log E_a| for kinematic log E_a in ({lo:g}, {hi:g}]: "
                             f"{int(sel.sum())} plans x {len(settles)}, median "
                             f"{np.median(both):.3f}, p95 {q(both, 0.95):.3f}, max "
                             f"{both.max():.3f}{ex}")
                print(lines[-1], flush=True)
        if not args.no_exact:
            for label, col in (("log E_a", 0), ("log E_m", 1)):
                lines.append(
                    f"|delta {label}| with exact slope (diagnostic, locomotion alone) over "
                    f"{len(rows)} plans: median {np.median(exact[:, col]):.3f}, p95 "
                    f"{q(exact[:, col], 0.95):.3f}, max {exact[:, col].max():.3f}")
                print(lines[-1], flush=True)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
