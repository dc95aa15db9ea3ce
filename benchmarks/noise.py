"""Heading errors in physics against their stochastic kinematic prediction (validation.noisy).

For T-OPT plans of a ``convnav experiment`` folder (m2 and m8, the first --trials trials),
each heading error level is rolled out in physics with --seeds seeds (robots' draws) and
predicted by the stochastic kinematic model with 20 realizations; the figure per plan is the
median physics log E_a minus the median kinematic one, with the seeds' range and the
realizations' 10-90% band (the comparison's own resolution). Beside it, the ideal robot in physics
(``phys ideal``, one rollout without imperfections): where it differs from the ideal
kinematic figure, that part of the difference is the testbed's or the robot's, not the
noise model's (``phys - kin`` against ``ideal diff``). Plans whose ideal kinematic log E_a
lies below the physics floor (--floor) are left out: there physics cannot follow any model.

    .venv/bin/python benchmarks/noise.py DIR [--trials 8] [--seeds 3] [--particles 8]
        [--timestep 0.005] [--realizations 20] [--threads 2] [--level both|noise|walk]
        [--methods m2,m8]

Beside each difference, its 90% bootstrap interval (physics seeds and kinematic
realizations resampled, 2000 draws, seed 0): the comparison's own sampling resolution.

--timestep 0.00125 runs at the default physics step (~4x slower, lower floor: pass
--floor -7.31, the default configuration's, as a bound).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from convnav.planfile import read_plan
from convnav.simulate import simulate
from validation.imperfections import Imperfections
from validation.noisy import noisy_kinematic
from validation.swarm import FAST_TIMESTEP_S, SwarmOptions, at_timestep, rollout

LEVELS = {"noise": ("noise 10 deg", Imperfections(heading_noise_deg=10.0)),
          "walk": ("walk 5 deg/sqrt(s)", Imperfections(heading_walk_deg=5.0))}


def median_difference_interval(phys: np.ndarray, kin: np.ndarray, rng: np.random.Generator,
                               draws: int = 2000) -> tuple[float, float]:
    """The 90% bootstrap interval of median(phys) - median(kin), each resampled."""
    p = np.median(rng.choice(phys, (draws, phys.size)), axis=1)
    k = np.median(rng.choice(kin, (draws, kin.size)), axis=1)
    lo, hi = np.percentile(p - k, [5, 95])
    return float(lo), float(hi)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--particles", type=int, default=8)
    ap.add_argument("--floor", type=float, default=-6.34,
                    help="physics floor log E_a (5 ms, 12 robots: -6.34)")
    ap.add_argument("--timestep", type=float, default=FAST_TIMESTEP_S,
                    help="physics step [s] (0.005; the default step is 0.00125)")
    ap.add_argument("--realizations", type=int, default=20,
                    help="kinematic realizations per plan and level (20)")
    ap.add_argument("--threads", type=int, default=2, help="MuJoCo threads (2)")
    ap.add_argument("--level", choices=["both", *LEVELS], default="both",
                    help="the heading error levels to run (both)")
    ap.add_argument("--methods", default="m2,m8",
                    help="the T-OPT methods whose plans are rolled out (m2,m8)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    print(f"physics at {1e3 * args.timestep:g} ms with {args.particles} robots + nominal, "
          f"{args.seeds} seeds; kinematic: {args.realizations} realizations")
    print(f"{'plan':10} {'level':24} {'ideal kin':>9} {'phys ideal':>10} {'phys med':>9} "
          f"{'kin med':>9} {'diff':>7}  {'diff 90%':>15}  {'phys seeds':>15}  "
          f"{'kin 10-90%':>15}")
    rng = np.random.default_rng(0)
    diffs: dict[str, list[float]] = {}
    for m in args.methods.split(","):
        for t in range(args.trials):
            path = args.folder / "plans" / f"{m}_{t:04d}.json"
            if not path.is_file():
                continue
            plan = read_plan(path)
            hill = plan.build_hill()
            ideal = simulate(plan, hill, particles=args.particles).log_E_a
            if ideal < args.floor:
                print(f"{path.stem:10} (ideal kinematic {ideal:+.2f} below the floor: skipped)")
                continue
            base = rollout(plan, hill, at_timestep(SwarmOptions(
                particles=args.particles, threads=args.threads), args.timestep)).log_E_a
            for key, (name, imp) in LEVELS.items():
                if args.level not in ("both", key):
                    continue
                phys = [rollout(plan, hill, at_timestep(SwarmOptions(
                    particles=args.particles, threads=args.threads,
                    imperfections=replace(imp, seed=s)), args.timestep))
                    for s in range(args.seeds)]
                kin = noisy_kinematic(plan, hill, imp, phys[0].time_scale,
                                      particles=args.particles,
                                      realizations=args.realizations)
                values = [p.log_E_a for p in phys]
                med = float(np.median(values))
                d = med - kin.median_log_E_a
                band = median_difference_interval(np.asarray(values), kin.log_E_a, rng)
                diffs.setdefault(name, []).append(d)
                lo, hi = np.percentile(kin.log_E_a, [10, 90])
                print(f"{path.stem:10} {name:24} {ideal:>+9.3f} {base:>+10.3f} {med:>+9.3f} "
                      f"{kin.median_log_E_a:>+9.3f} {d:>+7.3f}  "
                      f"[{band[0]:+.2f}, {band[1]:+.2f}]  "
                      f"[{min(values):+.2f}, {max(values):+.2f}]  [{lo:+.2f}, {hi:+.2f}]")
    for name, values in diffs.items():
        a = np.abs(values)
        print(f"{name}: |physics - kinematic| median {np.median(a):.3f}, max {a.max():.3f}, "
              f"within 0.15 on {int(np.sum(a <= 0.15))} of {a.size} plans")
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
