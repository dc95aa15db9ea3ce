"""Running an experiment: its units, one unit's work, and the executors.

A unit is one (method, trial) cell, an extra B-RRT seed of Fig. 2, or one T-OPT solve of the
path-weight sweep. ``run_unit`` plans and simulates one and never raises for a planner
failure; ``run_experiment`` runs what is missing in a folder, in this process, a process
pool or on a Dask cluster, and rebuilds the derived files. Progress goes to an optional
observer (the CLI draws it), so the library prints nothing.
"""

from __future__ import annotations

import json
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import StrEnum
from pathlib import Path
from typing import Any

from convnav.errors import InvalidParameterError, SimulationError, check_integer, json_number
from convnav.executors import EXECUTORS, map_units
from convnav.experiment.config import (
    FIGURE_RRT_SEEDS,
    MAX_JOBS,
    PARETO_RHO,
    PARETO_TRIALS,
    ExperimentConfig,
    hill_for,
    unit_seed,
)
from convnav.experiment.store import ExperimentStore
from convnav.flat import planning_slope
from convnav.methods import SEED_OF, plan_method, topt_preset
from convnav.metrics import acceleration_cost
from convnav.planfile import plan_to_json
from convnav.simulate import simulate
from convnav.topt import Topt
from convnav.topt.coarse import split_grid
from convnav.topt.presets import TOPT_PRESETS
from convnav.trials import experiment_pairs

# One Topt per process and hill, so that each worker compiles the NLPs once.
_TOPT: dict[str, Any] = {}
_PREPARED: set[tuple[str, str, int]] = set()  # (hill, preset, N) built ahead in this process


def _topt(hill_key: str) -> Any:
    if hill_key not in _TOPT:
        _TOPT[hill_key] = Topt(hill_for(json.loads(hill_key)))
    return _TOPT[hill_key]


def _prepare(hill_key: str, preset: str, start: Any, goal: Any) -> float | None:
    """On rough ground, the seconds spent building what ``preset``'s solves from ``start``
    to ``goal`` may need in this process, before the first trial here on its grid (a coarse
    raster's pairs differ: ``convnav.topt.coarse``) and outside its time
    (``convnav.topt.warm``); None when built already or on a smooth hill (its one shape is
    built by the first solve, within its time)."""
    topt = _topt(hill_key)
    options = split_grid(topt.hill, start, goal, TOPT_PRESETS[preset])
    key = (hill_key, preset, options.grid.n)
    if key in _PREPARED or not planning_slope(topt.work):
        return None
    if any(k[0] == hill_key and k[1] != preset for k in _PREPARED):
        # one preset's problems at a time: on topobathy m8's and m2's at N = 50 and 99 took
        # 16 GB in one worker, and two workers ran out of memory (a method's trials run
        # together, so few are built again)
        topt.forget()
        _PREPARED.difference_update({k for k in _PREPARED if k[0] == hill_key})
    _PREPARED.add(key)
    return float(topt.prepare(options))


class UnitKind(StrEnum):
    """A (method, trial) cell, an extra B-RRT seed of Fig. 2, or a path-weight solve."""

    TRIAL = "trial"
    FIGURE = "figure"
    PARETO = "pareto"


@dataclass(frozen=True)
class Unit:
    """One piece of work: a (method, trial) cell, a Fig. 2 seed or a Pareto (rho, trial)
    solve."""

    kind: UnitKind
    method: str
    trial: int
    start: tuple[float, float]
    goal: tuple[float, float]
    seed: int
    particles: int
    radius: float
    rho: float | None = None
    hill: str = '{"kind": "paper"}'  # the hill's spec, as sorted JSON

    @property
    def plan_name(self) -> str | None:
        """Where the unit's plan is kept, relative to DIR (None: not kept)."""
        if self.kind is UnitKind.TRIAL:
            return f"plans/{self.method}_{self.trial:04d}.json"
        if self.kind is UnitKind.FIGURE:
            return f"{self.key}.plan.json"
        return None

    @property
    def key(self) -> str:
        """Where the unit's row lives in DIR, without the .json suffix."""
        if self.kind == "figure":
            return f"figure/{self.method}_{self.trial:04d}_seed{self.seed}"
        if self.kind == "pareto":
            return f"pareto/{self.rho:g}/{self.trial:04d}"
        return f"rows/{self.method}/{self.trial:04d}"


def run_unit(unit: Unit) -> dict[str, Any]:
    """Plan and simulate one unit. Never raises for a planner failure: the row says why.
    Returns {"row": ..., "plan": plan JSON text or None}."""
    hill = hill_for(json.loads(unit.hill))
    row: dict[str, Any] = {"method": unit.method, "trial": unit.trial,
                           "start_x": unit.start[0], "start_y": unit.start[1],
                           "goal_x": unit.goal[0], "goal_y": unit.goal[1], "success": False,
                           "log_Ea": None, "log_Em": None, "J_accel": None, "time_s": None,
                           "path_length": None, "goal_reached": False, "path_max_D_m": None,
                           "path_contracting": None, "reason": ""}
    if unit.kind == "pareto":
        row["rho"] = unit.rho
    plan_text = None
    try:
        preset = "m2" if unit.kind == "pareto" else topt_preset(unit.method)
        setup = None if preset is None else _prepare(unit.hill, preset, unit.start, unit.goal)
        if setup is not None:
            row["setup_s"] = setup
        if unit.kind == "pareto":
            opts = TOPT_PRESETS["m2"]
            opts = replace(opts, weights=replace(opts.weights, rho=float(unit.rho or 0.0)))
            t0 = time.perf_counter()
            res = _topt(unit.hill).solve(unit.start, unit.goal, opts,
                                         method=f"m2 rho={unit.rho:g}")
            plan = res.plan if res.feasible else None
            status, seconds = res.status.value, res.solve_time_s or time.perf_counter() - t0
        else:
            out = plan_method(unit.method, hill, unit.start, unit.goal, seed=unit.seed,
                              topt=(_topt(unit.hill) if unit.method in (*TOPT_PRESETS, "m3s")
                                    else None))
            plan, status, seconds = out.plan, out.status, out.time_s
        row["time_s"] = seconds
        if plan is None:
            row["reason"] = f"no plan: {status}"
        else:
            plan_text = plan_to_json(plan)
            try:
                sim = simulate(plan, hill, particles=unit.particles, radius=unit.radius)
            except SimulationError as exc:  # the plan fails, not the run: say where
                row["reason"] = f"the executed plan stops: {exc}"
                return {"row": row, "plan": plan_text}
            row.update(log_Ea=json_number(sim.log_E_a), log_Em=json_number(sim.log_E_m),
                       J_accel=json_number(acceleration_cost(plan, sim.boundaries, hill)),
                       path_length=sim.path_length, goal_reached=bool(sim.goal_reached),
                       success=bool(sim.goal_reached),
                       path_max_D_m=json_number(sim.path_max_D_m),
                       path_contracting=sim.path_contracting)
            row["reason"] = "" if sim.goal_reached else "plan does not end in the goal square"
    except Exception as exc:  # a planner crash is a failed trial, not a failed run
        last = traceback.extract_tb(exc.__traceback__)[-1]
        row["reason"] = (f"error: {type(exc).__name__}: {exc} "
                         f"({Path(last.filename).name}:{last.lineno})")
        row["success"] = False
    return {"row": row, "plan": plan_text}


def experiment_units(c: ExperimentConfig) -> list[Unit]:
    """Every unit of the experiment, in order: the trials of each method, then the extras."""
    pairs = experiment_pairs(c.build_hill(), c.trials, c.seed, c.distance)
    key = json.dumps(c.hill_spec, sort_keys=True)
    radius = c.radius
    assert radius is not None  # resolved by the config
    out = []
    for m in c.methods:
        for t in range(c.trials):
            s, g = pairs[t]
            out.append(Unit(UnitKind.TRIAL, m, t, (float(s[0]), float(s[1])),
                            (float(g[0]), float(g[1])),
                            unit_seed(c.seed, t, SEED_OF.get(m, m)), c.particles, radius,
                            hill=key))
    if c.extras and "m3" in c.methods:
        s, g = pairs[0]
        for k in range(1, FIGURE_RRT_SEEDS + 1):
            out.append(Unit(UnitKind.FIGURE, "m3", 0, (float(s[0]), float(s[1])),
                            (float(g[0]), float(g[1])), k, c.particles, radius, hill=key))
    if c.extras:
        for rho in PARETO_RHO:
            for t in range(min(PARETO_TRIALS, c.trials)):
                s, g = pairs[t]
                out.append(Unit(UnitKind.PARETO, "m2", t, (float(s[0]), float(s[1])),
                                (float(g[0]), float(g[1])), 0, c.particles, radius,
                                rho, hill=key))
    return out



Observer = Callable[[Unit, dict[str, Any], bool], None]


def run_experiment(config: ExperimentConfig, out: str | Path, *, jobs: int = 1,
                   executor: str = "process", scheduler: str | None = None,
                   on_unit: Observer | None = None) -> dict[str, Any]:
    """Run (or resume) the experiment into the folder ``out``; returns the summary.

    ``on_unit(unit, row, fresh)``, if given, is called for every unit: first for those
    found done in ``out`` (fresh False), then for each as it finishes (fresh True), after
    its row is stored. ``jobs`` worker processes, or a Dask cluster at ``scheduler`` with
    ``executor="dask"``."""
    check_integer("jobs", jobs, low=1, high=MAX_JOBS)
    if executor not in EXECUTORS:
        raise InvalidParameterError(f"executor: must be 'process' or 'dask', got {executor!r}")
    if executor == "dask" and not scheduler:
        raise InvalidParameterError("scheduler: --executor dask needs --scheduler ADDRESS")
    store = ExperimentStore(config, out)
    store.prepare()
    units = experiment_units(config)
    todo = [u for u in units if not store.done(u.key, u.plan_name)]
    if on_unit is not None:
        left = set(todo)
        for u in units:
            if u not in left:
                on_unit(u, store.row(u.key), False)
    t0 = time.perf_counter()
    stream = map_units(run_unit, todo, jobs=jobs, executor=executor, scheduler=scheduler,
                       key=lambda u: f"convnav-{u.key}")
    for unit, result in stream:
        store.store(unit.key, result["row"], result["plan"], plan_name=unit.plan_name)
        if on_unit is not None:
            on_unit(unit, result["row"], True)
    return store.write_tables(time.perf_counter() - t0)


def progress_group(unit: Unit) -> str:
    """The progress display's group of a unit: its method for a trial, else its kind."""
    return unit.method if unit.kind is UnitKind.TRIAL else str(unit.kind)
