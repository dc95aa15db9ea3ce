"""The paper's experiment (sec. 3): methods m1-m11 over seeded random trials.

For each (method, trial): plan with :func:`convnav.methods.plan_method`, simulate the plan
(40 particles, r = eta = 0.05), and record success (a plan was found and its nominal ends in
the goal square), log E_a, log E_m, J_accel, planning time, path length and goal reached.
Every method gets the same start/goal pairs (``random_pairs(hill, trials, seed)``), so
comparisons are paired. RRT seeds derive from (seed, trial, method).

The folder's layout is described in ``convnav.experiment.store``.

Resuming: a run started again with the same arguments skips every unit whose row exists,
and all derived files are rebuilt from rows/, so they come out the same as an uninterrupted
run's (planning times are measured, so they are the only figures that differ). A DIR made
with other arguments is refused. A planner that raises records a failure row with the
reason; the run goes on.

Determinism: T-OPT and the RRT planners are deterministic given their seed, except that the
RRT presets also carry wall-time budgets (30 s, 10 s for RRT*); a trial that runs into one
depends on the machine's speed.

Modules: ``config`` (what runs), ``run`` (units, executors, ``run_experiment``), ``store``
(the folder), ``tables`` (summary, Table 1/2, significance), ``findings`` (the paper's
claims checked).
"""

from convnav.experiment.config import (
    CSV_COLUMNS,
    FIGURE_RRT_SEEDS,
    FORMAT,
    PARETO_RHO,
    PARETO_TRIALS,
    ExperimentConfig,
    ExperimentError,
    parse_methods,
    unit_seed,
)
from convnav.experiment.findings import findings
from convnav.experiment.run import (
    Unit,
    UnitKind,
    experiment_units,
    progress_group,
    run_experiment,
    run_unit,
)
from convnav.experiment.store import ExperimentStore, read_trials_csv, trials_csv
from convnav.experiment.tables import summarize

__all__ = [
    "CSV_COLUMNS", "FIGURE_RRT_SEEDS", "FORMAT", "PARETO_RHO", "PARETO_TRIALS",
    "ExperimentConfig", "ExperimentError", "ExperimentStore", "Unit", "UnitKind",
    "experiment_units", "findings", "parse_methods", "progress_group", "read_trials_csv",
    "run_experiment", "run_unit", "summarize", "trials_csv", "unit_seed",
]
