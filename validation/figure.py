"""A static figure of one physics comparison: the terrain's relief, the planned (kinematic)
nominal path, every physics robot's path, and the end clouds of both side by side.

Left: the whole map, with the kinematic nominal path (the plan) in blue, the physics robots'
paths in orange (the nominal one thicker) and the goal square. Right: the end clouds around
the kinematic nominal end: the kinematic particles' ends (blue) and the physics robots'
(orange), each with its log E_a, and the uncertainty circle they started on (dashed, moved
to the end) for scale.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from convnav.atomic import check_output_file, save_figure
from convnav.figures import plan_unit_name, relief
from convnav.hill import Hill
from validation.compare import Comparison

KIN, PHYS = "tab:blue", "tab:orange"


def check_figure_path(path: str | Path) -> Path:
    """Refuse a figure path before any work: a .png that may be written (not a link, FIFO
    or device)."""
    p = Path(path)
    if p.suffix != ".png":
        from convnav.errors import InvalidParameterError

        raise InvalidParameterError(f"--figure: the figure must be a .png file, got {p}")
    return check_output_file(p, "--figure")


def draw_comparison(cmp: Comparison, hill: Hill, path: str | Path) -> Path:
    """Draw ``cmp`` (``validation.compare.compare``) on ``hill`` into the PNG ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kin, phys = cmp.kinematic, cmp.physics
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.6),
                                 gridspec_kw={"width_ratios": [1.6, 1]})
    relief(ax, hill)
    tr = kin.trajectories
    if tr is not None:
        ax.plot(tr.nominal[:, 0], tr.nominal[:, 1], color=KIN, lw=1.2, zorder=5,
                label="plan (kinematic nominal)")
    for i in range(phys.paths.shape[1] - 1, -1, -1):
        ax.plot(phys.paths[:, i, 0], phys.paths[:, i, 1], color=PHYS,
                lw=1.4 if i == 0 else 0.35, alpha=1.0 if i == 0 else 0.6,
                label="physics nominal robot" if i == 0 else (
                    "physics robots" if i == 1 else None))
    _goal(ax, cmp)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"{cmp.plan.method or 'plan'}: {phys.paths.shape[1] - 1} robots + nominal "
                 "in MuJoCo", fontsize=9)

    centre = np.asarray(kin.end, dtype=float)
    _cloud(bx, kin.particle_ends - centre, KIN, f"kinematic, log E_a {kin.log_E_a:+.2f}")
    _cloud(bx, phys.particle_ends - centre, PHYS, f"physics, log E_a {phys.log_E_a:+.2f}")
    ang = np.linspace(0.0, 2.0 * np.pi, 200)
    r = kin.radius
    bx.plot(r * np.cos(ang), r * np.sin(ang), color="0.4", lw=0.8, ls="--",
            label=f"start circle, r = {r:g}")
    bx.set_aspect("equal")
    unit = plan_unit_name(hill)
    bx.set_xlabel(f"x - kinematic end [{unit}]")
    bx.set_ylabel(f"y - kinematic end [{unit}]")
    bx.legend(fontsize=7, loc="best")
    bx.set_title(f"end clouds: verdict {cmp.verdict.value}", fontsize=9)
    fig.tight_layout()
    out = save_figure(fig, path, dpi=120)
    plt.close(fig)
    return out


def _goal(ax: Any, cmp: Comparison) -> None:
    c, w = np.asarray(cmp.plan.goal, dtype=float), cmp.plan.goal_half_width
    sq = c + w * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]])
    ax.plot(sq[:, 0], sq[:, 1], color="gold", lw=1.5, label="goal square")


def _cloud(ax: Any, pts: np.ndarray, color: str, label: str) -> None:
    ax.scatter(pts[:, 0], pts[:, 1], s=9, color=color, label=label)
    if pts.shape[0] >= 3:
        from convnav.geometry import convex_hull

        hull = convex_hull(pts)
        loop = np.vstack([hull, hull[:1]])
        ax.plot(loop[:, 0], loop[:, 1], color=color, lw=0.8)
