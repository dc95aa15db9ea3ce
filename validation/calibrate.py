"""Measuring the testbed's resolution floor for one configuration (``validation.verdict``).

Method. Physics cannot shrink a cloud below the scatter that the robots pick up on their
own, so over plans that the kinematic model says contract far more than that, physics
log E_a levels off: that level is the floor. The calibration

1. plans T-OPT m2, m8 and m9 (the smooth, strongly convergent methods) on up to ``pairs``
   seeded start/goal pairs (``calibration_pairs``: drawn as the experiment draws them, in
   blocks of PAIR_BLOCK with a seed derived from ``seed`` and the block, so that more pairs
   extend the same list; seed 11 by default, so that the calibration plans are not the
   physics benchmark's, which uses seed 7);
2. keeps adding the plans whose kinematic log E_a is at or below
   ``threshold`` (-8: about a unit below where physics levels off with the 1.25 ms step,
   ~-7; -6.5 served the 5 ms step, which levels off near -5.5), which are saturated (about
   one T-OPT plan in fifty on the paper hill; the calibration reports how many physics
   still follows within the verdict's tolerance, and says when most do: its floor is then
   only an upper bound);
3. rolls each out in physics with the configuration's options, and the first
   ``rerun_plans`` (10) once more with the settle time changed by ``rerun_settle_s``: the
   run-to-run spread, reported beside the floor (the floor's interval already carries it,
   since each plan's figure is one realization);
4. takes the floor as the ``quantile`` (0.9) of the first runs' physics log E_a: nine in
   ten saturated plans reach it, so a plan whose physics does not (by more than the
   verdict's 0.15) disagrees with its kinematic prediction beyond the testbed's limit;
5. stops adding plans once there are ``min_plans`` (10) and the floor's 95% bootstrap
   interval (the plans resampled, ``validation.verdict.floor_interval``) has a half-width
   of at most ``target_half_width`` (0.15), or at ``max_plans`` (100); the interval is
   stored with the floor.

Every attempt (a pair and method: infeasible, not saturated, or rolled out with its figures)
is appended to a journal (``Journal``, one JSON line each, flushed to disk), whose first
line names the configuration and the calibration's options. Run again with the same
options and the journal is replayed instead of re-planned and re-rolled, so a calibration
stopped part-way (an hour or more on 2 cores) resumes where it stopped, and the journal is
the evidence behind the stored floor.

The floor is for the robot count it was measured with (the hull of more robots samples
more of their scatter and comes out larger); a count without a calibration gets no floor.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from convnav.atomic import atomic_write_text, check_output_file
from convnav.errors import check_integer, check_number
from convnav.hill import Hill, PaperHill
from convnav.scale import default_goal_half_width
from convnav.simulate import simulate
from convnav.topt import Topt
from convnav.topt.presets import topt_preset
from convnav.trials import experiment_pairs
from validation.compare import compare
from validation.swarm import SwarmOptions
from validation.terrain import build_terrain
from validation.verdict import (
    BOOTSTRAP_LEVEL,
    BOOTSTRAP_RESAMPLES,
    CALIBRATION_FORMAT,
    DEFAULT_CALIBRATION,
    TOLERANCE,
    CalibrationError,
    Resolution,
    configuration,
    floor_interval,
    read_calibrations,
)

CALIBRATION_METHODS = ("m2", "m8", "m9")
JOURNAL_FORMAT = "convnav-calibration-journal/1"
PAIR_BLOCK = 100


def calibration_pairs(hill: Hill, n: int, seed: int) -> Iterator[NDArray[np.float64]]:
    """The first ``n`` calibration pairs, (2, 2) each: blocks of PAIR_BLOCK pairs as
    ``experiment_pairs`` draws them, block b with the seed SeedSequence([seed, b]), drawn
    as they are reached. The first n pairs of a longer list are the same, so a journal stays
    valid when ``pairs`` grows."""
    for b in range(math.ceil(n / PAIR_BLOCK)):
        block_seed = int(np.random.SeedSequence([seed, b]).generate_state(1)[0])
        # the whole block is drawn whatever n: a shorter draw is not a prefix of a longer
        block = experiment_pairs(hill, PAIR_BLOCK, block_seed)
        yield from block[:n - b * PAIR_BLOCK]


@dataclass(frozen=True)
class CalibrationOptions:
    """How the floor is measured (see the module docstring)."""

    pairs: int = 3000
    seed: int = 11
    threshold: float = -8.0
    quantile: float = 0.9
    rerun_settle_s: float = 0.37
    min_plans: int = 10
    max_plans: int = 100
    target_half_width: float = 0.15
    rerun_plans: int = 10

    def __post_init__(self) -> None:
        check_integer("pairs", self.pairs, low=1)
        check_integer("seed", self.seed, low=0)
        check_integer("min_plans", self.min_plans, low=2)
        check_integer("max_plans", self.max_plans, low=self.min_plans)
        check_integer("rerun_plans", self.rerun_plans, low=1)
        check_number("threshold", self.threshold)
        check_number("quantile", self.quantile, low=0.0)
        if self.quantile > 1.0:
            raise CalibrationError(f"`quantile` must be in [0, 1], got {self.quantile!r}")
        check_number("rerun_settle_s", self.rerun_settle_s, low=0.0)
        check_number("target_half_width", self.target_half_width, low=0.0, strict=True)

    def enough(self, phys: list[float]) -> bool:
        """Enough saturated plans: at least min_plans, and the floor's bootstrap interval
        no wider than 2 target_half_width (or max_plans reached)."""
        if len(phys) >= self.max_plans:
            return True
        if len(phys) < self.min_plans:
            return False
        _, lo, hi = floor_interval(phys, self.quantile)
        return 0.5 * (hi - lo) <= self.target_half_width


class Journal:
    """A calibration's attempts, one JSON line each, appended and flushed as they finish.

    The first line is ``header`` (the configuration and the calibration's options); a
    journal with another header belongs to another calibration and is refused. A last line
    cut off by a stop mid-write is dropped; a corrupt line elsewhere is refused."""

    def __init__(self, path: str | Path, header: dict[str, Any]) -> None:
        self.path = check_output_file(path, "--journal")
        self.attempts: dict[tuple[int, str], dict[str, Any]] = {}
        head = json.dumps(header, sort_keys=True)
        if not self.path.exists() or self.path.stat().st_size == 0:
            self._append(head)
            return
        data = self.path.read_bytes()
        if not data.endswith(b"\n"):  # stopped mid-write: drop the partial line
            data = data[:data.rfind(b"\n") + 1]
            with open(self.path, "r+b") as f:
                f.truncate(len(data))
        lines = data.decode("utf-8", errors="replace").splitlines()
        try:
            first = json.loads(lines[0]) if lines else None
        except json.JSONDecodeError:
            first = None
        if first != json.loads(head):
            raise CalibrationError(
                f"`--journal` {self.path} belongs to another calibration (other "
                "configuration, seed, threshold or methods); give another path")
        for n, line in enumerate(lines[1:], start=2):
            try:
                rec = json.loads(line)
                self.attempts[(int(rec["pair"]), str(rec["method"]))] = rec
            except (json.JSONDecodeError, KeyError, TypeError, ValueError):
                raise CalibrationError(
                    f"`--journal` {self.path}: line {n} is not a calibration attempt") from None

    def add(self, record: dict[str, Any]) -> None:
        """Append one attempt (a dict with ``pair``, ``method`` and ``outcome``)."""
        self.attempts[(record["pair"], record["method"])] = record
        self._append(json.dumps(record))

    def _append(self, line: str) -> None:
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(line + "\n")
            f.flush()
            os.fsync(f.fileno())


def journal_header(options: SwarmOptions, how: CalibrationOptions,
                   hill: Hill) -> dict[str, Any]:
    """What a journal's attempts depend on: the configuration and the options that decide
    which plans are drawn, which count as saturated and how they are rolled out."""
    return {"format": JOURNAL_FORMAT,
            "configuration": configuration(options, hill, default_goal_half_width(hill)),
            "seed": how.seed, "threshold": how.threshold,
            "methods": list(CALIBRATION_METHODS), "rerun_settle_s": how.rerun_settle_s,
            "rerun_plans": how.rerun_plans}


def default_journal(options: SwarmOptions, how: CalibrationOptions,
                    hill: Hill | None = None) -> Path:
    """``logs/calibrate-<digest>.jsonl``: one journal per calibration, so that the same
    command resumes its own and no other."""
    header = journal_header(options.for_hill(hill or PaperHill()), how, hill or PaperHill())
    digest = hashlib.sha256(json.dumps(header, sort_keys=True).encode()).hexdigest()[:12]
    return Path("logs") / f"calibrate-{digest}.jsonl"


def calibrate(options: SwarmOptions, how: CalibrationOptions | None = None,
              progress: Callable[[str], None] | None = None,
              hill: Hill | None = None, journal: str | Path | None = None) -> dict[str, Any]:
    """Measure the floor for ``options`` on ``hill`` (the paper hill by default; pairs as
    the experiment draws them, ``convnav.trials.experiment_pairs``, at the hill's default
    radius); returns the calibration entry (not written). ``journal``: the attempts' file
    (``Journal``), replayed where it already holds them; None keeps them in memory. Raises
    CalibrationError when fewer than ``min_plans`` saturated plans are found."""
    how = how or CalibrationOptions()
    say = progress or (lambda _line: None)
    hill = hill or PaperHill()
    options = options.for_hill(hill)
    record = Journal(journal, journal_header(options, how, hill)) if journal else None
    if record is not None and record.attempts:
        say(f"resuming from {record.path}: {len(record.attempts)} attempts recorded")
    terrain: Any = None
    topt = Topt(hill)
    none = Resolution(None, None, "calibration run")
    rows: list[dict[str, Any]] = []
    def done() -> bool:
        return how.enough([r["phys_log_Ea"] for r in rows if r["invalid"] == 0
                           and math.isfinite(r["phys_log_Ea"])])

    def attempt(i: int, method: str, start: Any, goal: Any) -> dict[str, Any]:
        nonlocal terrain
        res = topt.solve(start, goal, topt_preset(method), method=method)
        if not res.feasible:
            return {"pair": i, "method": method, "outcome": "infeasible",
                    "status": res.status.value}
        kin = simulate(res.plan, hill, particles=options.particles).log_E_a
        if kin > how.threshold:
            return {"pair": i, "method": method, "outcome": "unsaturated", "kin_log_Ea": kin}
        if terrain is None:  # built once, and only when a plan needs it
            terrain = build_terrain(hill, options.terrain)
        first = compare(res.plan, hill, options, terrain, resolution=none)
        again = None
        if len(rows) < how.rerun_plans:
            again = compare(res.plan, hill,
                            replace(options, settle_s=options.settle_s + how.rerun_settle_s),
                            terrain, resolution=none)
        return {"pair": i, "method": method, "outcome": "rolled",
                "kin_log_Ea": first.kinematic.log_E_a, "phys_log_Ea": first.physics.log_E_a,
                "phys_log_Ea_rerun": None if again is None else again.physics.log_E_a,
                "d_log_Em": first.delta_log_E_m,
                "invalid": len(first.physics.invalid)
                           + (0 if again is None else len(again.physics.invalid))}

    for i, (start, goal) in enumerate(calibration_pairs(hill, how.pairs, how.seed)):
        if done():
            break
        for method in CALIBRATION_METHODS:
            if done():
                break
            kept = None if record is None else record.attempts.get((i, method))
            rec = kept if kept is not None else attempt(i, method, start, goal)
            if kept is None and record is not None:
                record.add(rec)
            again_text = "" if kept is None else " (journal)"
            if rec["outcome"] == "infeasible":
                say(f"pair {i} {method}: no feasible plan ({rec['status']}){again_text}")
            elif rec["outcome"] == "unsaturated":
                say(f"pair {i} {method}: kinematic {rec['kin_log_Ea']:+.3f}, not saturated"
                    + again_text)
            else:
                row = {k: rec[k] for k in ("pair", "method", "kin_log_Ea", "phys_log_Ea",
                                           "phys_log_Ea_rerun", "d_log_Em", "invalid")}
                rows.append(row)
                rerun = ("" if row["phys_log_Ea_rerun"] is None
                         else f" / {row['phys_log_Ea_rerun']:+.3f}")
                say(f"pair {i} {method}: kinematic {row['kin_log_Ea']:+.3f}, physics "
                    f"{row['phys_log_Ea']:+.3f}{rerun}{again_text}")
    valid = [r for r in rows if r["invalid"] == 0 and math.isfinite(r["phys_log_Ea"])]
    if len(valid) < how.min_plans:
        raise CalibrationError(
            f"calibration: only {len(valid)} saturated plans (kinematic log E_a <= "
            f"{how.threshold}) among {how.pairs} pairs; need {how.min_plans} (raise --pairs)")
    phys = np.array([r["phys_log_Ea"] for r in valid])
    spread = np.array([abs(r["phys_log_Ea"] - r["phys_log_Ea_rerun"]) for r in valid
                       if r["phys_log_Ea_rerun"] is not None])
    floor, lo, hi = floor_interval(phys, how.quantile)
    em = np.abs([r["d_log_Em"] for r in valid])
    # A plan that physics follows within the verdict's tolerance is not saturated; when most
    # are, the quantile above is only an upper bound of the floor (lower the threshold).
    following = int(np.sum(np.abs(phys - np.array([r["kin_log_Ea"] for r in valid]))
                           <= TOLERANCE))
    source = (f"python -m validation calibrate ({datetime.date.today().isoformat()}): "
              f"{how.quantile:g} quantile of physics log E_a over {len(valid)} saturated "
              f"T-OPT plans (m2, m8, m9 on {how.pairs} pairs, seed {how.seed}; kinematic "
              f"log E_a <= {how.threshold:g}) with {options.particles} robots; physics "
              f"median {float(np.median(phys)):+.2f}, range [{phys.min():+.2f}, "
              f"{phys.max():+.2f}]; run-to-run |difference| median "
              f"{float(np.median(spread)):.3f}, max {float(spread.max()):.3f} (first "
              f"{spread.size} plans rolled out twice); "
              f"{following} of {len(valid)} within {TOLERANCE} of their kinematic log E_a"
              + (" (most are not saturated: the floor is an upper bound)"
                 if 2 * following > len(valid) else "")
              + f"; {BOOTSTRAP_LEVEL:.0%} bootstrap interval [{lo:+.2f}, {hi:+.2f}] "
              f"(half-width {0.5 * (hi - lo):.2f})")
    return {"configuration": configuration(options, hill, default_goal_half_width(hill)),
            "log_E_a": round(floor, 4), "interval": [round(lo, 4), round(hi, 4)],
            "log_E_m": None, "source": source,
            "statistics": {"plans": len(valid), "median": float(np.median(phys)),
                           "min": float(phys.min()), "max": float(phys.max()),
                           "run_to_run_median": float(np.median(spread)),
                           "run_to_run_max": float(spread.max()),
                           "abs_d_log_Em_max": float(em.max()),
                           "following_kinematic": following,
                           "quantile": how.quantile, "threshold": how.threshold,
                           "bootstrap": {"resamples": BOOTSTRAP_RESAMPLES,
                                         "level": BOOTSTRAP_LEVEL, "seed": 0}},
            "plans": rows}


def store_calibration(entry: dict[str, Any], path: str | Path | None = None) -> Path:
    """Add ``entry`` to the calibration file, replacing one for the same configuration."""
    p = Path(path) if path is not None else DEFAULT_CALIBRATION
    entries = read_calibrations(p) if p.exists() else []
    kept = [e for e in entries if e["configuration"] != entry["configuration"]]
    doc = {"format": CALIBRATION_FORMAT, "calibrations": [*kept, entry]}
    return atomic_write_text(p, json.dumps(doc, indent=1) + "\n")
