"""An experiment's folder: config.json, one atomic row file per unit, and derived files.

Layout of DIR:

| path | what |
|---|---|
| config.json | what was run: trials, seed, methods, particles, radius, the presets' parameters |
| rows/<method>/<trial>.json | one finished trial, written atomically as it ends |
| plans/<method>_<trial>.json | its plan (convnav-plan/1), written before the row |
| figure/m3_<trial>_seed<k>.json | an extra B-RRT seed of Fig. 2 (and its .plan.json) |
| pareto/<rho>/<trial>.json | the path-weight sweep for the price-of-convergence figure |
| trials.csv, table1.md, table2.md, significance.md, summary.json | derived from rows/ only |
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from convnav.atomic import atomic_write_text
from convnav.errors import PlanFormatError
from convnav.experiment.config import (
    CSV_COLUMNS,
    PARETO_RHO,
    PARETO_TRIALS,
    ExperimentConfig,
    ExperimentError,
)
from convnav.experiment.tables import significance_md, summarize, table1_md, table2_md
from convnav.planfile import read_json_file, read_plan, read_text_file


class ExperimentStore:
    """An experiment's folder: its config, what is done, the rows and the derived files."""

    def __init__(self, config: ExperimentConfig, out: str | Path):
        self.config, self.dir = config, Path(out)

    # -- setup -------------------------------------------------------------------------------
    def prepare(self) -> None:
        """Create DIR, or check that it holds this very experiment."""
        want = self.config.to_json()
        cfg = self.dir / "config.json"
        if cfg.exists():
            try:
                have = read_json_file(cfg, "experiment config")
            except PlanFormatError as exc:
                raise ExperimentError(f"out: {exc}; nothing was changed") from None
            if not isinstance(have, dict):
                raise ExperimentError(f"out: {cfg} is not an experiment configuration (a "
                                      "JSON object); nothing was changed")
            if have != want:
                diff = [k for k in want if have.get(k) != want[k]] or ["format"]
                raise ExperimentError(
                    f"out: {self.dir} holds an experiment with different "
                    f"{', '.join(diff)}; use a new folder (nothing was changed)")
        elif self.dir.exists() and any(self.dir.iterdir()):
            raise ExperimentError(f"out: {self.dir} exists, is not empty and holds no "
                                  "config.json; use a new folder")
        else:
            atomic_write_text(cfg, json.dumps(want, indent=2, sort_keys=True) + "\n")

    def done(self, key: str, plan_name: str | None = None) -> bool:
        """True when the unit with this key has an intact row in DIR and, if it succeeded
        and keeps a plan (``plan_name``), an intact plan. A damaged row or plan (truncated,
        empty, ``{}``) counts as not done, so the unit is run again and both rewritten."""
        row = _load_row(self.dir / f"{key}.json", *_cell(key))
        if row is None:
            return False
        if row["success"] and plan_name is not None:
            try:
                read_plan(self.dir / plan_name)
            except PlanFormatError:
                return False
        return True

    def row(self, key: str) -> dict[str, Any]:
        """The stored row of a unit (which ``done`` found intact)."""
        row = _load_row(self.dir / f"{key}.json")
        if row is None:
            raise ExperimentError(f"out: {self.dir / key}.json is damaged")
        return row

    def store(self, key: str, row: dict[str, Any], plan_text: str | None, *,
              plan_name: str | None) -> None:
        """Keep one finished unit: its plan (when it has one and ``plan_name`` says where),
        then its row, each written atomically, so a row never exists without its plan."""
        if plan_text is not None and plan_name is not None:
            atomic_write_text(self.dir / plan_name, plan_text)
        atomic_write_text(self.dir / f"{key}.json", json.dumps(row, sort_keys=True) + "\n")

    # -- results -------------------------------------------------------------------------------
    def rows(self) -> list[dict[str, Any]]:
        """The stored (method, trial) rows, in method and trial order."""
        out = []
        for m in self.config.methods:
            for t in range(self.config.trials):
                row = _load_row(self.dir / "rows" / m / f"{t:04d}.json", m, t)
                if row is not None:
                    out.append(row)
        return out

    def pareto_rows(self) -> list[dict[str, Any]]:
        """The stored rows of the path-weight sweep."""
        out = []
        for rho in PARETO_RHO if self.config.extras else ():
            for t in range(min(PARETO_TRIALS, self.config.trials)):
                row = _load_row(self.dir / "pareto" / f"{rho:g}" / f"{t:04d}.json")
                if row is not None:
                    out.append(row)
        return out

    def write_tables(self, wall_s: float | None = None) -> dict[str, Any]:
        """Rebuild trials.csv, the tables and summary.json from the rows; returns the
        summary. ``wall_s`` is this run's wall time, added to the folder's total."""
        rows = self.rows()
        atomic_write_text(self.dir / "trials.csv", trials_csv(rows))
        summary = summarize(rows, self.config.methods, self.pareto_rows())
        if wall_s is not None:
            prev = self.dir / "summary.json"
            summary["wall_s_last_run"] = wall_s
            before = 0.0
            try:  # derived: a damaged summary.json is rebuilt, its total restarted
                old = read_json_file(prev, "summary") if prev.is_file() else {}
                total = old.get("wall_s_total", 0.0) if isinstance(old, dict) else 0.0
                before = float(total) if isinstance(total, int | float) else 0.0
            except PlanFormatError:
                pass
            summary["wall_s_total"] = before + wall_s
        atomic_write_text(self.dir / "table1.md", table1_md(summary))
        atomic_write_text(self.dir / "table2.md", table2_md(summary))
        atomic_write_text(self.dir / "significance.md", significance_md(summary))
        atomic_write_text(self.dir / "summary.json", json.dumps(summary, indent=2) + "\n")
        return summary


ROW_KEYS = ("method", "trial", "success", "reason")


def _cell(key: str) -> tuple[str | None, int | None]:
    """The (method, trial) a ``rows/<method>/<trial>`` key names; (None, None) else."""
    parts = key.split("/")
    if len(parts) == 3 and parts[0] == "rows" and parts[2].isdigit():
        return parts[1], int(parts[2])
    return None, None


def _load_row(path: Path, method: str | None = None,
              trial: int | None = None) -> dict[str, Any] | None:
    """A stored row, or None when it is missing or damaged: not a regular file of bounded
    size, not JSON, not an object, without its method, trial, success and reason, with
    figures that are not numbers, or claiming another method or trial than its file."""
    if not path.exists() and not path.is_symlink():
        return None
    try:
        row = read_json_file(path, "row")
    except PlanFormatError:
        return None
    if not isinstance(row, dict) or any(k not in row for k in ROW_KEYS) \
            or not isinstance(row["success"], bool):
        return None
    if (method is not None and row["method"] != method) or (
            trial is not None and row["trial"] != trial):
        return None
    numeric = ("log_Ea", "log_Em", "J_accel", "time_s", "path_length", "path_max_D_m")
    if any(row.get(k) is not None and (isinstance(row[k], bool)
                                       or not isinstance(row[k], int | float))
           for k in numeric):
        return None
    return row


def _csv_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def trials_csv(rows: Sequence[dict[str, Any]]) -> str:
    """The rows as trials.csv text (CSV_COLUMNS, one row per (method, trial))."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in rows:
        w.writerow([_csv_value(r.get(c)) for c in CSV_COLUMNS])
    return buf.getvalue()


def read_trials_csv(path: str | Path) -> list[dict[str, Any]]:
    """trials.csv back into rows (numbers as floats, flags as bools, blanks as None), read
    as a bounded regular file; ExperimentError naming the file, line and column for one
    that is truncated or malformed."""
    text = read_text_file(path, "trials.csv")
    reader = csv.DictReader(io.StringIO(text, newline=""))
    header = reader.fieldnames or []
    missing = [c for c in ("method", "trial", "success") if c not in header]
    if missing:
        raise ExperimentError(f"{path}: not a trials table (no `{missing[0]}` column)")
    out = []
    for line, rec in enumerate(reader, start=2):
        row: dict[str, Any] = {}
        for k, v in rec.items():
            if k is None or v is None:
                raise ExperimentError(f"{path}, line {line}: {len(header)} columns expected "
                                      "(the file is truncated or malformed)")
            try:
                if k in ("method", "reason"):
                    row[k] = v
                elif k == "trial":
                    row[k] = int(v)
                elif k in ("success", "goal_reached", "path_contracting"):
                    if v not in ("", "0", "1"):
                        raise ValueError(v)
                    row[k] = None if v == "" else v == "1"
                else:
                    row[k] = float(v) if v != "" else None
            except ValueError:
                raise ExperimentError(f"{path}, line {line}: `{k}` is {v!r}, not a value of "
                                      "its column") from None
        out.append(row)
    return out


