"""Strict contraction made exact: curvature cells and instant infeasibility certificates.

Lemma 2 (eq. 15): a heading with D_m < 0 exists at q for power p iff
det(H(q)) (p - 1) < 0. On a curve where the Gaussian curvature is zero (det H = 0) no p
works, so a path with D_m < 0 at every point never crosses such a curve: it stays in one
connected component of {det H > 0} or {det H < 0}, a *curvature cell*, and uses p < 1 in
a cell of positive curvature, p > 1 in one of negative curvature. On the paper hill
det H = cos u (2 u sin u - cos u) with u = x (1 + y), so its cells are bands in u.

Cells are computed on a lattice over the hill's domain (spacing 0.005 plan units by
default, 801 x 501 nodes on the paper map): the sign of det H at every node, and the
connected components of each sign with 8-connectivity (diagonal neighbours join, so two
regions touching at a lattice square's corner count as one cell: the lattice can only merge
true cells, never split one, except through a neck narrower than the spacing). A point is
looked up by the exact sign of det H at the point and the labels of same-sign nodes of the
lattice square around it (then of the 4 x 4 nodes around it); a point with no such node is
*unresolved* (it lies in a sliver thinner than the lattice) and no certificate is issued
for it. The stated margin is therefore the spacing: features of the zero-curvature set
narrower than it may be missed, which can only withhold a certificate, or (for a neck
narrower than the spacing joining two regions) issue one that a path through the neck
would contradict.

A certificate (``certify``) proves that no path with D_m < 0 everywhere joins the start to
the goal square: p = 1 only (Lemma 1), the start on a zero-curvature curve, a start cell
whose sign needs a p outside the bounds, or a goal square that meets no lattice square of
the start's region. For the last, the regions are taken generously (*reach labels*):
lattice nodes near the zero-curvature curve (|det H| at most its gradient times the
lattice diagonal) count for both signs, and every node of every lattice square that meets
the goal square counts, so a cell that enters the goal square in a sliver between nodes,
or joins itself through a neck thinner than the lattice, keeps the certificate withheld.
``tests/test_contraction.py`` checks certificates against the exact cells of the paper
hill (bands in u) and of a separable grid hill with a sliver.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from convnav.errors import InvalidParameterError
from convnav.hill import Hill, curvature_numerator

FloatArray = NDArray[np.float64]
DEFAULT_SPACING = 0.005  # plan units
MAX_NODES = 4_000_000
CHUNK = 65_536
ZERO_FRACTION = 1e-12  # |det H| below this fraction of its largest value counts as zero


class ContractionCheck(StrEnum):
    """Where the D_m < 0 planners require D_m < 0: along the whole executed path (default)
    or at the waypoints / tree nodes only (the paper's reading)."""

    PATH = "path"
    WAYPOINTS = "waypoints"


@dataclass(frozen=True)
class CurvatureCells:
    """The curvature cells of a hill on a lattice.

    ``x`` (nx,), ``y`` (ny,): the lattice; ``sign`` (ny, nx): sign of det H at each node
    (rows along y, like a heightfield); ``labels`` (ny, nx): the cell of each node, 1 ..
    n_cells (0 where det H is zero); ``cell_sign`` (n_cells + 1,): each cell's sign
    (entry 0 is 0)."""

    x: FloatArray
    y: FloatArray
    sign: NDArray[np.int8]
    labels: NDArray[np.int32]
    cell_sign: NDArray[np.int8]
    spacing: float
    reach: NDArray[np.int32] | None = None

    @property
    def n_cells(self) -> int:
        """How many cells the lattice found."""
        return int(self.cell_sign.size - 1)

    def _block(self, q: FloatArray, half: int) -> tuple[slice, slice]:
        ix = int(np.clip(math.floor((q[0] - self.x[0]) / self.spacing), 0, self.x.size - 2))
        iy = int(np.clip(math.floor((q[1] - self.y[0]) / self.spacing), 0, self.y.size - 2))
        return (slice(max(iy - half + 1, 0), iy + half + 1),
                slice(max(ix - half + 1, 0), ix + half + 1))

    def cell_of(self, hill: Hill, q: ArrayLike) -> int:
        """The cell of point q: 0 where det H(q) = 0 (no p contracts there), -1 where the
        lattice cannot resolve it (see the module text)."""
        pt = np.asarray(q, dtype=float).reshape(2)
        s = int(np.sign(float(curvature_numerator(hill, pt))))
        if s == 0:
            return 0
        for half in (1, 2):
            rows, cols = self._block(pt, half)
            lab = self.labels[rows, cols][self.sign[rows, cols] == s]
            found = np.unique(lab[lab > 0])
            if found.size == 1:
                return int(found[0])
            if found.size > 1:
                return -1
        return -1

    def _square_nodes(self, center: ArrayLike, half_width: float) -> tuple[slice, slice]:
        """The lattice nodes of every lattice square that meets the square
        |q - center|_inf <= half_width (clipped to the lattice)."""
        c = np.asarray(center, dtype=float).reshape(2)
        lo = (np.array([c[0] - half_width, c[1] - half_width]) - [self.x[0], self.y[0]])
        hi = (np.array([c[0] + half_width, c[1] + half_width]) - [self.x[0], self.y[0]])
        i0 = np.clip(np.floor(lo / self.spacing).astype(int), 0, None)
        i1 = np.ceil(hi / self.spacing).astype(int) + 1
        return slice(int(i0[1]), int(min(i1[1], self.y.size))), \
            slice(int(i0[0]), int(min(i1[0], self.x.size)))

    def reach_labels(self, sign: int, q: ArrayLike | None = None, *,
                     center: ArrayLike | None = None, half_width: float = 0.0) -> set[int]:
        """The reach labels (``curvature_cells``) of the given sign at the nodes of the
        lattice square holding point q, or of every lattice square meeting the square
        around ``center``; 0 (none) left out."""
        assert self.reach is not None
        where = center if q is None else q
        assert where is not None
        rows, cols = self._square_nodes(where, half_width if q is None else 0.0)
        lab = self.reach[0 if sign > 0 else 1][rows, cols]
        return {int(v) for v in np.unique(lab) if v > 0}

    def cells_in_square(self, hill: Hill, center: ArrayLike, half_width: float) -> set[int]:
        """The cells that the square |q - center|_inf <= half_width (clipped to the
        lattice) meets: the labels of its lattice nodes and the cells of its corners, edge
        midpoints and centre. May contain -1 (an unresolved point) and 0."""
        c = np.asarray(center, dtype=float).reshape(2)
        x0, x1 = max(c[0] - half_width, self.x[0]), min(c[0] + half_width, self.x[-1])
        y0, y1 = max(c[1] - half_width, self.y[0]), min(c[1] + half_width, self.y[-1])
        if x0 > x1 or y0 > y1:
            return set()
        cols = (self.x >= x0) & (self.x <= x1)
        rows = (self.y >= y0) & (self.y <= y1)
        out = {int(v) for v in np.unique(self.labels[np.ix_(rows, cols)])}
        for px in (x0, 0.5 * (x0 + x1), x1):
            for py in (y0, 0.5 * (y0 + y1), y1):
                out.add(self.cell_of(hill, (px, py)))
        return out


_CACHE: dict[tuple[str, float], CurvatureCells] = {}


def curvature_cells(hill: Hill, spacing: float | None = None) -> CurvatureCells:
    """The curvature cells of ``hill`` on a lattice of ``spacing`` (built once per hill and
    spacing in a process, ~0.1 s on the paper map at the default spacing, 0.005 map units:
    0.005 plan units on the paper's map, ``convnav.scale``)."""
    if spacing is None:
        from convnav.scale import plan_scale

        spacing = DEFAULT_SPACING * plan_scale(hill)
    if not (isinstance(spacing, int | float) and math.isfinite(spacing) and spacing > 0):
        raise InvalidParameterError(f"`spacing` must be a finite number > 0, got {spacing!r}")
    key = (json.dumps(hill.spec(), sort_keys=True, default=str), float(spacing))
    if key in _CACHE:
        return _CACHE[key]
    d = hill.domain
    nx = math.ceil((d.x_max - d.x_min) / spacing) + 1
    ny = math.ceil((d.y_max - d.y_min) / spacing) + 1
    if nx * ny > MAX_NODES:
        raise InvalidParameterError(
            f"`spacing` {spacing:g} makes {nx} x {ny} lattice nodes; at most {MAX_NODES}")
    x = np.linspace(d.x_min, d.x_max, nx)
    y = np.linspace(d.y_min, d.y_max, ny)
    grid = np.stack(np.meshgrid(x, y), -1)  # (ny, nx, 2)
    det = curvature_numerator(hill, grid)
    scale = float(np.max(np.abs(det))) if det.size else 0.0
    sign = np.where(np.abs(det) <= ZERO_FRACTION * scale, 0, np.sign(det)).astype(np.int8)
    eight = np.ones((3, 3), dtype=int)
    pos, n_pos = ndimage.label(sign > 0, structure=eight)
    neg, n_neg = ndimage.label(sign < 0, structure=eight)
    labels = np.where(neg > 0, neg + n_pos, pos).astype(np.int32)
    cell_sign = np.concatenate([[0], np.ones(n_pos), -np.ones(n_neg)]).astype(np.int8)
    # Nodes where the zero-curvature curve may pass within a lattice diagonal (|det H| no
    # larger than its gradient times the diagonal) join the regions of both signs in the
    # reach labels that certificates use, so that a cell joined through a neck thinner than
    # the lattice is not split: the lattice may merge cells there, never split them.
    slope = _det_gradient_norm(hill, grid)
    uncertain = (sign == 0) | (np.abs(det) <= slope * spacing * math.sqrt(2.0))
    reach = np.stack([ndimage.label((sign > 0) | uncertain, structure=eight)[0],
                      ndimage.label((sign < 0) | uncertain, structure=eight)[0]]
                     ).astype(np.int32)
    cells = CurvatureCells(x, y, sign, labels, cell_sign, float(spacing), reach)
    _CACHE[key] = cells
    return cells


def _det_gradient_norm(hill: Hill, grid: FloatArray) -> FloatArray:
    """|grad det H| at the lattice nodes (ny, nx), from the third derivatives (in chunks,
    so a large lattice never holds more than CHUNK points' derivatives at once)."""
    flat = grid.reshape(-1, 2)
    out = np.empty(flat.shape[0])
    for i in range(0, flat.shape[0], CHUNK):
        q = flat[i:i + CHUNK]
        h, t = hill.hessian(q), hill.third_derivatives(q)
        # d det H / dq_k = h_yy T_xxk + h_xx T_yyk - 2 h_xy T_xyk
        d = (h[:, 1, 1, None] * t[:, 0, 0, :] + h[:, 0, 0, None] * t[:, 1, 1, :]
             - 2.0 * h[:, 0, 1, None] * t[:, 0, 1, :])
        out[i:i + CHUNK] = np.linalg.norm(d, axis=-1)
    return out.reshape(grid.shape[:-1])


@dataclass(frozen=True)
class Certificate:
    """A proof that no path with D_m < 0 at every point reaches the goal square.

    ``reason``: ``p_is_one`` (Lemma 1), ``zero_curvature`` (the start is on a zero-curvature
    curve), ``no_power`` (the start's cell needs p on the other side of 1 than the bounds
    allow) or ``cross_cell`` (the goal square lies in other cells than the start)."""

    reason: str
    message: str
    start_cell: int | None = None
    start_sign: int | None = None
    goal_cells: tuple[int, ...] = ()
    p_bounds: tuple[float, float] = (0.0, 0.0)

    @property
    def status_text(self) -> str:
        """The one-line status a planner prints."""
        return f"infeasible (curvature certificate, {self.reason}): {self.message}"

    def to_json(self) -> dict[str, Any]:
        """The certificate as a JSON-ready object (the ``certificate`` field of --json)."""
        return {"reason": self.reason, "message": self.message,
                "start_cell": self.start_cell, "start_sign": self.start_sign,
                "goal_cells": list(self.goal_cells), "p_bounds": list(self.p_bounds)}


def _sign_word(s: int) -> str:
    return "K > 0, needs p < 1" if s > 0 else "K < 0, needs p > 1"


def certify(hill: Hill, start: ArrayLike, goal: ArrayLike, goal_half_width: float,
            p_bounds: tuple[float, float],
            cells: CurvatureCells | None = None) -> Certificate | None:
    """A certificate that D_m < 0 along a whole path from ``start`` into the goal square is
    impossible with p in ``p_bounds``, or None when the pair may be feasible."""
    lo, hi = float(p_bounds[0]), float(p_bounds[1])
    bounds = (lo, hi)
    q0 = np.asarray(start, dtype=float).reshape(2)
    at = f"({q0[0]:.6g}, {q0[1]:.6g})"
    if lo == hi == 1.0:
        return Certificate("p_is_one", "D_m < 0 is impossible with p = 1 anywhere (Lemma 1)",
                           p_bounds=bounds)
    s = int(np.sign(float(curvature_numerator(hill, q0))))
    if s == 0:
        return Certificate("zero_curvature", f"the start {at} lies on a zero-curvature "
                           "curve, where no p gives D_m < 0 (Lemma 2)", p_bounds=bounds)
    if (s > 0 and not lo < 1.0) or (s < 0 and not hi > 1.0):
        return Certificate("no_power", f"the start {at} has {_sign_word(s)}, and p is "
                           f"bounded to [{lo:g}, {hi:g}] (Lemma 2, eq. 15)", start_sign=s,
                           p_bounds=bounds)
    cells = cells or curvature_cells(hill)
    c0 = cells.cell_of(hill, q0)
    if c0 <= 0:
        return None
    # The proof: the start's region (the reach labels of sign s at its lattice square's
    # nodes) shares no label with any lattice square that meets the goal square.
    if cells.reach is not None:
        mine = cells.reach_labels(s, q0)
        if not mine or mine & cells.reach_labels(s, center=goal, half_width=goal_half_width):
            return None
    found = cells.cells_in_square(hill, goal, goal_half_width)
    if -1 in found or c0 in found:
        return None
    others = tuple(sorted(c for c in found if c > 0))
    g = np.asarray(goal, dtype=float).reshape(2)
    return Certificate(
        "cross_cell",
        f"the start {at} lies in curvature cell {c0} ({_sign_word(s)}) and the goal square "
        f"around ({g[0]:.6g}, {g[1]:.6g}) only in cells {list(others)}: a path with "
        "D_m < 0 throughout cannot cross the zero-curvature curve between them (Lemma 2)",
        start_cell=c0, start_sign=s, goal_cells=others, p_bounds=bounds)
