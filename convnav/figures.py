"""Figures of an experiment folder (matplotlib, PNG, DIR/figures/), drawn from what the
experiment stored: its rows, plans and Pareto sweep. Plans are re-simulated (deterministic,
~40 ms each) where a figure needs particle paths.

| file | what |
|---|---|
| fig1_divergence.png | paper Fig. 1: the most diverging m1 plan, the most converging T-OPT one |
| fig2_map.png | paper Fig. 2 (a): topographic map with gradient arrows |
| fig2_topt_vs_brrt.png | paper Fig. 2 (b): T-OPT against B-RRT runs of trial 0 |
| fig2_particles.png | paper Fig. 2 (c): particles of T-OPT and the straight line |
| fig2_p.png | paper Fig. 2 (d): p per waypoint for T-OPT and the B-RRTs |
| log_ea_distribution.png | log E_a per method over successful trials |
| price_of_convergence.png | mean path length against mean log E_a as rho sweeps |
| curvature_cells.png | the curvature cells (sign of K, numbered), with the D_m < 0 plans |
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from convnav.atomic import check_output_folder, save_figure
from convnav.errors import InvalidParameterError, PlanFormatError
from convnav.hill import Hill, PaperHill
from convnav.plan import Plan
from convnav.planfile import read_json_file, read_plan
from convnav.simulate import simulate


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _load(dir_: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    if not (dir_ / "summary.json").exists():
        raise InvalidParameterError(f"dir: {dir_} holds no experiment (no summary.json)")
    from convnav.experiment import read_trials_csv

    try:
        summary = read_json_file(dir_ / "summary.json", "experiment summary")
        rows = read_trials_csv(dir_ / "trials.csv")
    except (OSError, ValueError, KeyError) as exc:
        raise InvalidParameterError(
            f"dir: {dir_}'s summary.json or trials.csv is damaged ({exc}); run the experiment "
            "again with the same arguments to rebuild them") from None
    if not isinstance(summary, dict):
        raise InvalidParameterError(f"dir: {dir_ / 'summary.json'} is not a summary object")
    return summary, rows


def _hill(dir_: Path) -> Hill:
    """The experiment's hill (its config.json's ``hill``; the paper hill when absent)."""
    from convnav.experiment.config import hill_for

    try:
        config = read_json_file(dir_ / "config.json", "experiment config")
    except (OSError, ValueError):
        config = {}
    spec = config.get("hill") if isinstance(config, dict) else None
    return PaperHill() if not isinstance(spec, dict) else hill_for(spec)


def _plan(dir_: Path, method: str, trial: int) -> Plan | None:
    """A stored plan, None when absent; a damaged one is an error naming the file."""
    p = dir_ / "plans" / f"{method}_{trial:04d}.json"
    if not p.exists():
        return None
    try:
        return read_plan(p)
    except PlanFormatError as exc:
        raise InvalidParameterError(f"dir: plan {p} is damaged ({exc}); run the experiment "
                                    "again with the same arguments to redo it") from None


def plan_unit_name(hill: Any) -> str:
    """The plan unit's name: metres on a DEM (``plan_unit_m`` of them), else plan units."""
    m = getattr(hill, "plan_unit_m", None)
    return "plan units" if m is None else ("m" if m == 1 else f"{m:g} m")


def relief(ax: Any, hill: Any, arrows: bool = False, colorbar: bool = True) -> None:
    """The hill's height as filled contours with a labelled colour bar, axes in plan units
    (metres on a DEM); ``arrows`` adds the gradient's direction coloured by |grad h|."""
    d = hill.domain
    xs, ys = np.linspace(d.x_min, d.x_max, 161), np.linspace(d.y_min, d.y_max, 101)
    gx, gy = np.meshgrid(xs, ys)
    h = hill.height(np.stack([gx, gy], -1))
    filled = ax.contourf(gx, gy, h, levels=14, cmap="terrain", alpha=0.55)
    ax.contour(gx, gy, h, levels=filled.levels, colors="0.55", linewidths=0.4)
    unit = plan_unit_name(hill)
    if colorbar:
        ax.figure.colorbar(filled, ax=ax, shrink=0.85, label=f"height h [{unit}]")
    if arrows:
        ax_, ay_ = np.meshgrid(np.linspace(d.x_min, d.x_max, 17), np.linspace(d.y_min, d.y_max, 11))
        g = hill.gradient(np.stack([ax_, ay_], -1))
        n = np.linalg.norm(g, axis=-1, keepdims=True)
        u = g / np.maximum(n, 1e-12)
        q = ax.quiver(ax_, ay_, u[..., 0], u[..., 1], n[..., 0], cmap="viridis", scale=30)
        ax.figure.colorbar(q, ax=ax, shrink=0.85, label="|grad h| (slope)")
    ax.set_aspect("equal")
    ax.set_xlim(d.x_min, d.x_max)
    ax.set_ylim(d.y_min, d.y_max)
    ax.set_xlabel(f"x [{unit}]")
    ax.set_ylabel(f"y [{unit}]")


def _goal(ax: Any, plan: Plan) -> None:
    c, w = np.asarray(plan.goal), plan.goal_half_width
    sq = c + w * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]])
    ax.plot(sq[:, 0], sq[:, 1], color="gold", lw=1.5)


def _cloud(ax: Any, plan: Plan, hill: Hill, color: str, label: str) -> Any:
    res = simulate(plan, hill, keep_trajectories=True)
    tr = res.trajectories
    assert tr is not None
    ax.plot(tr.nominal[:, 0], tr.nominal[:, 1], color=color, lw=1.2, label=label)
    for i in range(0, tr.particles.shape[1], 4):
        ax.plot(tr.particles[:, i, 0], tr.particles[:, i, 1], color=color, lw=0.3, alpha=0.5)
    ax.scatter(res.particle_ends[:, 0], res.particle_ends[:, 1], s=3, color=color)
    return res


def draw_all(dir_: str | Path) -> list[Path]:
    """Draw every figure into DIR/figures/; returns the files written."""
    d = Path(dir_)
    out = check_output_folder(d / "figures", "figures")  # before anything is read or drawn
    summary, rows = _load(d)
    plt = _plt()
    hill = _hill(d)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        path = out / name
        save_figure(fig, path, dpi=130)
        plt.close(fig)
        written.append(path)

    ok = [r for r in rows if r["success"] and r["log_Ea"] is not None]
    # Fig. 1: diverging (shortest) against converging (T-OPT).
    div = max((r for r in ok if r["method"] in ("m1",)), key=lambda r: r["log_Ea"], default=None)
    conv = min((r for r in ok if r["method"] in ("m8", "m2")), key=lambda r: r["log_Ea"],
               default=None)
    pair = [(r, None if r is None else _plan(d, r["method"], r["trial"])) for r in (div, conv)]
    if any(plan is not None for _, plan in pair):  # plans/ is not stored everywhere
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
        for ax, (r, plan), color, title in ((axes[0], pair[0], "tab:red", "diverging"),
                                            (axes[1], pair[1], "tab:blue", "converging")):
            relief(ax, hill)
            if r is None or plan is None:
                ax.set_title(f"{title}: no {'m1' if title == 'diverging' else 'm2/m8'} plan "
                             "stored", fontsize=9)
            if r is not None:
                if plan is not None:
                    _cloud(ax, plan, hill, color, r["method"])
                    _goal(ax, plan)
                    ax.set_title(f"{title}: {r['method']} trial {r['trial']}, "
                                 f"log E_a {r['log_Ea']:+.2f}")
        save(fig, "fig1_divergence.png")

    # Fig. 2 (a): map.
    fig, ax = plt.subplots(figsize=(7, 4.5))
    relief(ax, hill, arrows=True)
    ax.set_title(f"{'the paper hill' if isinstance(hill, PaperHill) else 'the hill'}: height "
                 "and the gradient's direction")
    save(fig, "fig2_map.png")

    topt = _plan(d, "m8", 0) or _plan(d, "m2", 0)
    brrts = [p for p in [_plan(d, "m3", 0)] if p is not None]
    for path in sorted((d / "figure").glob("m3_0000_seed*.plan.json")) \
            if (d / "figure").exists() else []:
        brrts.append(read_plan(path))
    if topt is not None or brrts:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        relief(ax, hill)
        for i, p in enumerate(brrts[:5]):
            tb = simulate(p, hill, particles=3, keep_trajectories=True).trajectories
            assert tb is not None
            ax.plot(tb.nominal[:, 0], tb.nominal[:, 1], color="tab:orange", lw=0.9,
                    label="B-RRT (m3)" if i == 0 else None)
        if topt is not None:
            tt = simulate(topt, hill, particles=3, keep_trajectories=True).trajectories
            assert tt is not None
            ax.plot(tt.nominal[:, 0], tt.nominal[:, 1], color="tab:blue", lw=1.8,
                    label=f"T-OPT ({topt.method})")
            _goal(ax, topt)
        ax.legend(fontsize=7)
        ax.set_title("trial 0: T-OPT against B-RRT runs")
        save(fig, "fig2_topt_vs_brrt.png")

    if topt is not None:
        from convnav.planners.shortest import straight_line_plan

        straight = straight_line_plan(hill, topt.start, topt.goal)
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
        for ax, p, color, label in ((axes[0], straight, "tab:red", "straight line, p = 1"),
                                    (axes[1], topt, "tab:blue", f"T-OPT {topt.method}")):
            relief(ax, hill)
            res = _cloud(ax, p, hill, color, label)
            _goal(ax, p)
            ax.set_title(f"{label}: E_a {res.E_a:.3g}, E_m {res.E_m:.3g}", fontsize=9)
        save(fig, "fig2_particles.png")

        fig, ax = plt.subplots(figsize=(7, 3))
        ax.step(np.arange(len(topt.segments)), topt.segments.p, where="post", color="tab:blue",
                lw=1.8, label=f"T-OPT {topt.method}")
        for i, p in enumerate(brrts[:5]):
            ax.step(np.arange(len(p.segments)), p.segments.p, where="post", color="tab:orange",
                    lw=0.7, alpha=0.8, label="B-RRT (m3)" if i == 0 else None)
        ax.set_xlabel("waypoint / action")
        ax.set_ylabel("p")
        ax.legend(fontsize=7)
        save(fig, "fig2_p.png")

    methods = [m for m in summary["methods"]
               if any(r["method"] == m for r in ok)]
    if methods:
        fig, ax = plt.subplots(figsize=(8, 3.8))
        data = [[r["log_Ea"] for r in ok if r["method"] == m] for m in methods]
        ax.boxplot(data, tick_labels=methods, showfliers=True)
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_ylabel("log E_a (successful trials)")
        save(fig, "log_ea_distribution.png")

    front = [f for f in summary.get("pareto", []) if f["log_Ea"] is not None]
    if front or methods:
        from convnav.experiment import PARETO_TRIALS

        fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
        for ax, key, label in ((axes[0], "log_Ea", "mean log E_a"),
                               (axes[1], "log_Em", "mean log E_m")):
            pts = [f for f in front if f.get(key) is not None]
            if pts:
                ax.plot([f[key] for f in pts], [f["path_length"] for f in pts], "o-",
                        color="tab:blue", label="T-OPT m2, rho swept")
                for f in pts:
                    ax.annotate(f"rho={f['rho']:g}", (f[key], f["path_length"]), fontsize=6)
            # The methods over the same trials as the sweep, so that the points compare.
            for m in methods:
                sub = [r for r in ok if r["method"] == m and r["trial"] < PARETO_TRIALS
                       and r.get(key) is not None]
                if sub:
                    x = float(np.mean([r[key] for r in sub]))
                    y = float(np.mean([r["path_length"] for r in sub]))
                    ax.scatter(x, y, marker="s", s=18, color="0.3",
                               label="methods (first trials)" if m == methods[0] else None)
                    ax.annotate(m, (x, y), fontsize=7)
            ax.set_xlabel(label)
            ax.set_ylabel(f"mean path length [{plan_unit_name(hill)}]")
            ax.set_title(f"the price of convergence: {label[5:]}")
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7)
        save(fig, "price_of_convergence.png")

    fig, ax = plt.subplots(figsize=(7, 4.5))
    draw_cells(ax, hill)
    dm_plans = [p for p in (_plan(d, r["method"], r["trial"]) for r in ok
                            if r["method"] in ("m5", "m6", "m7")) if p is not None]
    for i, plan in enumerate(dm_plans):
        tr = simulate(plan, hill, particles=3, keep_trajectories=True).trajectories
        assert tr is not None
        ax.plot(tr.nominal[:, 0], tr.nominal[:, 1], color="k", lw=0.9,
                label="D_m < 0 plans (m5, m6, m7)" if i == 0 else None)
    if dm_plans:
        ax.legend(fontsize=7, loc="lower right")
    save(fig, "curvature_cells.png")
    return written


def draw_cells(ax: Any, hill: Any) -> None:
    """The curvature cells of ``hill`` on ``ax``: red where K > 0 (D_m < 0 needs p < 1),
    blue where K < 0 (p > 1), each cell numbered as ``convnav.contraction`` numbers it."""
    from matplotlib.colors import ListedColormap

    from convnav.contraction import curvature_cells

    cells = curvature_cells(hill)
    ax.pcolormesh(cells.x, cells.y, cells.sign, cmap=ListedColormap(["#9ecae1", "white",
                                                                     "#fcbba1"]),
                  vmin=-1, vmax=1, shading="nearest", rasterized=True)
    ax.contour(cells.x, cells.y, cells.sign, levels=[-0.5, 0.5], colors="0.3",
               linewidths=0.6)
    for c in range(1, cells.n_cells + 1):
        iy, ix = np.nonzero(cells.labels == c)
        k = int(np.argmin(np.hypot(ix - ix.mean(), iy - iy.mean())))  # a node of the cell
        ax.annotate(str(c), (cells.x[ix[k]], cells.y[iy[k]]), fontsize=7, ha="center")
    d = hill.domain
    ax.set_aspect("equal")
    ax.set_xlim(d.x_min, d.x_max)
    ax.set_ylim(d.y_min, d.y_max)
    ax.set_xlabel(f"x [{plan_unit_name(hill)}]")
    ax.set_ylabel(f"y [{plan_unit_name(hill)}]")
    ax.set_title(f"curvature cells ({cells.n_cells}): red K > 0 (p < 1), blue K < 0 (p > 1)",
                 fontsize=9)
