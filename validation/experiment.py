"""The paper's claims re-tested in physics: every successful plan of a ``convnav experiment``
folder rolled out by the swarm, with the verdict against the resolution floor.

    python -m validation experiment DIR [--methods m1,...|all] [--trials K] [--particles P]
                                        [--jobs J] [--executor process|dask --scheduler A]

For every (method, trial) of the chosen methods and the first K trials whose row in DIR is
a success, one swarm rollout with P robots (``validation.compare``: the kinematic figures
are recomputed with the same P particles). Layout of DIR/physics/:

| path | what |
|---|---|
| config.json | what was run: particles, the swarm's configuration, the floor used |
| rows/<method>/<trial>.json | one rollout, written atomically as it ends, with its plan's SHA-256 |
| physics.csv | derived from rows/: ``PHYSICS_COLUMNS`` |
| table.md, summary.json, figures/ | derived (``validation.physics_tables``) |

Resuming: started again, only missing rows are run; an identical rerun changes nothing. A
plan that changed since its row was written, a config.json for other settings, or a
physics.csv that is not this tool's are refused with one line, and nothing is written.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from convnav.atomic import atomic_write_text, check_output_folder, file_sha256
from convnav.errors import ConvnavError, PlanFormatError, check_integer, json_number
from convnav.executors import EXECUTORS, map_units
from convnav.experiment import read_trials_csv
from convnav.planfile import read_json_file, read_plan, read_text_file
from validation.swarm import SwarmOptions
from validation.verdict import Resolution, configuration, resolution_for

FORMAT = "convnav-physics-experiment/1"
VERDICTS = ("agrees", "below_resolution", "disagrees")
PHYSICS_COLUMNS = ["method", "trial", "kin_log_Ea", "kin_log_Em", "phys_log_Ea",
                   "phys_log_Em", "phys_goal_reached", "verdict", "invalid", "wall_s",
                   "realtime_factor"]


class PhysicsExperimentError(ConvnavError):
    """A physics experiment that cannot run as asked (its folder disagrees with it)."""


@dataclass(frozen=True)
class PhysicsUnit:
    """One rollout: a stored plan, the swarm's options and the floor to judge against."""

    method: str
    trial: int
    plan_path: str
    plan_sha256: str
    options: SwarmOptions
    resolution: Resolution

    @property
    def key(self) -> str:
        """Where the unit's row lives in DIR/physics, without the .json suffix."""
        return f"rows/{self.method}/{self.trial:04d}"


def run_physics_unit(unit: PhysicsUnit) -> dict[str, Any]:
    """Roll one plan out and judge it; the row (never raises for a physics failure: a
    rollout with invalid robots is a row with them named and the verdict disagrees)."""
    from validation.compare import compare

    plan = read_plan(unit.plan_path)
    t = time.perf_counter()
    c = compare(plan, plan.build_hill(), unit.options, resolution=unit.resolution)
    return {"method": unit.method, "trial": unit.trial,
            "kin_log_Ea": json_number(c.kinematic.log_E_a),
            "kin_log_Em": json_number(c.kinematic.log_E_m),
            "phys_log_Ea": json_number(c.physics.log_E_a),
            "phys_log_Em": json_number(c.physics.log_E_m),
            "phys_goal_reached": bool(c.physics.goal_reached),
            "verdict": c.verdict.value if c.physics.valid else "disagrees",
            "invalid": "; ".join(c.physics.invalid),
            "wall_s": time.perf_counter() - t,
            "realtime_factor": json_number(c.physics.realtime_factor),
            "plan_sha256": unit.plan_sha256}


def physics_csv(rows: Sequence[dict[str, Any]]) -> str:
    """physics.csv text: PHYSICS_COLUMNS, one row per (method, trial)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(PHYSICS_COLUMNS)
    for r in rows:
        w.writerow(["" if r.get(c) is None else (("1" if r[c] else "0")
                    if isinstance(r.get(c), bool) else r[c]) for c in PHYSICS_COLUMNS])
    return buf.getvalue()


class PhysicsStore:
    """DIR/physics: its config, rows and derived files."""

    def __init__(self, exp_dir: Path) -> None:
        self.exp = exp_dir
        self.dir = exp_dir / "physics"

    def prepare(self, want: dict[str, Any]) -> None:
        """Create DIR/physics, or check that it holds this physics experiment and that its
        physics.csv is this tool's."""
        cfg = self.dir / "config.json"
        if os.path.lexists(cfg):
            try:
                have = read_json_file(cfg, "physics config")
            except PlanFormatError as exc:
                raise PhysicsExperimentError(f"{exc}; nothing was changed") from None
            if have != want:
                keys = [k for k in want if not isinstance(have, dict) or have.get(k) != want[k]]
                raise PhysicsExperimentError(
                    f"{self.dir} holds a physics experiment with different "
                    f"{', '.join(keys) or 'settings'}; use the --particles, --timestep and "
                    "calibration it was run with, or move it away (nothing was changed)")
        csv_path = self.dir / "physics.csv"
        if os.path.lexists(csv_path):
            try:
                text = read_text_file(csv_path, "physics.csv")
                header = next(csv.reader(io.StringIO(text)))
            except (PlanFormatError, csv.Error, StopIteration):
                header = []
            if header != PHYSICS_COLUMNS:
                raise PhysicsExperimentError(
                    f"{csv_path} is not a physics table of this tool (damaged or edited); "
                    "move it away to have it rebuilt (nothing was changed)")
        if not cfg.exists():
            atomic_write_text(cfg, json.dumps(want, indent=2, sort_keys=True) + "\n")

    def row(self, key: str) -> dict[str, Any] | None:
        """A stored row, or None when missing or damaged (then it is run again): not a
        bounded regular file of JSON, without every column, figures that are not numbers,
        or a method and trial other than its file's."""
        path = self.dir / f"{key}.json"
        if not os.path.lexists(path):
            return None
        try:
            row = read_json_file(path, "physics row")
        except PlanFormatError:
            return None
        if not isinstance(row, dict) or not all(c in row for c in PHYSICS_COLUMNS):
            return None
        _, method, trial = key.split("/")
        if row["method"] != method or row["trial"] != int(trial):
            return None
        numbers = ("kin_log_Ea", "kin_log_Em", "phys_log_Ea", "phys_log_Em", "wall_s",
                   "realtime_factor")
        if any(row[c] is not None and (isinstance(row[c], bool)
                                       or not isinstance(row[c], int | float))
               for c in numbers) or row["verdict"] not in VERDICTS:
            return None
        return row

    def all_rows(self, units: Sequence[PhysicsUnit]) -> list[dict[str, Any]]:
        """Every intact row of the folder for these units (the folder's whole table, so
        that a run on fewer methods or trials never shrinks it)."""
        return [r for u in units if (r := self.row(u.key)) is not None]

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold DIR/physics/.lock for the run: a second run on the same folder is refused
        with one line instead of doing the same work."""
        import fcntl

        self.dir.mkdir(parents=True, exist_ok=True)
        path = self.dir / ".lock"
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        except OSError as exc:
            raise PhysicsExperimentError(f"{path}: cannot be opened as a lock "
                                         f"({exc.strerror or exc})") from None
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise PhysicsExperimentError(
                    f"{self.dir} is in use by another python -m validation experiment; wait "
                    "for it to end (it resumes from what the other wrote)") from None
            yield
        finally:
            os.close(fd)

    def store(self, key: str, row: dict[str, Any]) -> None:
        """Keep one finished rollout, atomically."""
        atomic_write_text(self.dir / f"{key}.json", json.dumps(row, sort_keys=True) + "\n")


def experiment_hill(exp_dir: Path) -> tuple[Any, float]:
    """The hill and uncertainty radius of a ``convnav experiment`` folder's config.json."""
    from convnav.experiment.config import hill_for

    config = read_json_file(exp_dir / "config.json", "experiment config")
    if not isinstance(config, dict):
        raise PhysicsExperimentError(f"{exp_dir / 'config.json'} is not an experiment "
                                     "configuration (a JSON object)")
    spec = config.get("hill", {"kind": "paper"})
    radius = config.get("radius", 0.05)
    if not isinstance(spec, dict) or not isinstance(radius, int | float):
        raise PhysicsExperimentError(f"{exp_dir / 'config.json'}: `hill` must be a hill "
                                     "object and `radius` a number")
    return hill_for(spec), float(radius)


def check_experiment_folder(d: Path) -> None:
    """A folder written by ``convnav experiment``, or PhysicsExperimentError saying why."""
    if not d.is_dir():
        raise PhysicsExperimentError(f"{d} is not a folder (give a folder written by "
                                     "convnav experiment)")
    if not os.path.lexists(d / "config.json") or not os.path.lexists(d / "trials.csv"):
        raise PhysicsExperimentError(f"{d} is not a convnav experiment folder (no config.json "
                                     "and trials.csv)")


def physics_units(exp_dir: Path, methods: Sequence[str] | None, trials: int | None,
                  options: SwarmOptions, resolution: Resolution) -> list[PhysicsUnit]:
    """The successful (method, trial) cells of DIR's trials.csv, in method and trial order.
    Method names read from DIR become path components, so each must be a known method
    name; every plan path is checked to lie inside DIR."""
    from convnav.methods import DESCRIPTIONS

    check_experiment_folder(exp_dir)
    config = read_json_file(exp_dir / "config.json", "experiment config")
    if not isinstance(config, dict) or not isinstance(config.get("methods", []), list):
        raise PhysicsExperimentError(f"{exp_dir / 'config.json'} is not an experiment "
                                     "configuration (a JSON object with a `methods` list)")
    known = list(config.get("methods", []))
    for m in known:
        if not isinstance(m, str) or m not in DESCRIPTIONS:
            raise PhysicsExperimentError(f"{exp_dir / 'config.json'}: `methods` holds "
                                         f"{m!r}, which is not a method name")
    chosen = known if methods is None else list(methods)
    for m in chosen:
        if m not in known:
            raise PhysicsExperimentError(f"methods: {m!r} is not in {exp_dir} (it has "
                                         f"{', '.join(known)})")
    rows = read_trials_csv(exp_dir / "trials.csv")
    out = []
    for m in chosen:
        for r in rows:
            if r["method"] != m or not r["success"] or (trials is not None
                                                        and r["trial"] >= trials):
                continue
            plan = exp_dir / "plans" / f"{m}_{r['trial']:04d}.json"
            if exp_dir.resolve() not in plan.resolve().parents:
                raise PhysicsExperimentError(f"{plan} lies outside {exp_dir}; refused")
            if not plan.is_file():
                raise PhysicsExperimentError(f"{plan}: the plan of a successful row is "
                                             "missing; rerun convnav experiment on DIR")
            out.append(PhysicsUnit(m, r["trial"], str(plan), file_sha256(plan), options,
                                   resolution))
    return out


Observer = Callable[[PhysicsUnit, dict[str, Any], bool], None]


def run_physics_experiment(exp_dir: str | Path, *, methods: Sequence[str] | None = None,
                           trials: int | None = None, options: SwarmOptions | None = None,
                           jobs: int = 1, executor: str = "process",
                           scheduler: str | None = None, calibration: str | Path | None = None,
                           on_unit: Observer | None = None) -> dict[str, Any]:
    """Run (or resume) the physics experiment on DIR; returns the summary."""
    d = Path(exp_dir)
    check_experiment_folder(d)
    check_output_folder(d / "physics", "physics")
    for sub in ("rows", "figures"):  # before any rollout: what the run will write into
        check_output_folder(d / "physics" / sub, f"physics/{sub}")
    check_integer("jobs", jobs, low=1, high=256)
    if trials is not None:
        check_integer("trials", trials, low=1)
    if executor not in EXECUTORS:
        raise PhysicsExperimentError(f"executor: must be 'process' or 'dask', got {executor!r}")
    hill, radius = experiment_hill(d)
    o = (options or SwarmOptions()).for_hill(hill)
    resolution = resolution_for(o, calibration, hill=hill, radius=radius)
    units = physics_units(d, methods, trials, o, resolution)
    every = physics_units(d, None, None, o, resolution)  # the folder's whole table
    store = PhysicsStore(d)
    with store.lock():
        return _run_locked(store, d, units, every, o, resolution, jobs, executor, scheduler,
                           on_unit)


def _run_locked(store: PhysicsStore, d: Path, units: list[PhysicsUnit],
                every: list[PhysicsUnit], o: SwarmOptions, resolution: Resolution, jobs: int,
                executor: str, scheduler: str | None, on_unit: Observer | None
                ) -> dict[str, Any]:
    from validation.physics_tables import write_physics_tables

    hill, radius = experiment_hill(d)
    stored = {u.key: store.row(u.key) for u in units}
    for u in units:  # a changed plan is refused before anything runs or is written
        row = stored[u.key]
        if row is not None and row.get("plan_sha256") != u.plan_sha256:
            raise PhysicsExperimentError(
                f"{u.plan_path} changed since its physics row {store.dir / u.key}.json was "
                "written; move DIR/physics away to redo it (nothing was changed)")
    store.prepare({"format": FORMAT, "configuration": configuration(o, hill, radius),
                   "resolution": resolution.to_json()})
    todo = [u for u in units if stored[u.key] is None]
    if on_unit is not None:
        for u in units:
            done = stored[u.key]
            if done is not None:
                on_unit(u, done, False)
    t0 = time.perf_counter()
    for unit, row in map_units(run_physics_unit, todo, jobs=jobs, executor=executor,
                               scheduler=scheduler, key=lambda u: f"physics-{u.key}"):
        store.store(unit.key, row)
        stored[unit.key] = row
        if on_unit is not None:
            on_unit(unit, row, True)
    rows = store.all_rows(every)
    atomic_write_text(store.dir / "physics.csv", physics_csv(rows))
    return write_physics_tables(store.dir, rows, resolution, time.perf_counter() - t0)
