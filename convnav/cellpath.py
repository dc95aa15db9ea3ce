"""A path on the curvature-cell map along which D_m < 0 can hold: T-OPT m5's initial guess.

The search graph is the cell lattice (``convnav.contraction``) thinned to ``spacing``,
restricted to the start's cell. Each node moves to the lattice nodes up to 3 steps away
that have a direction of their own (32 directions). A move is allowed when its direction,
taken as the heading relative to the local gradient, lies in the open interval of
contracting headings (``divergence.contracting_headings``, eq. 13) at both of its ends,
for one of the powers on the side of 1 that Lemma 2 needs in this cell (a quarter, half,
three quarters and all of the way from 1 to p_min where K > 0, to p_max where K < 0).
Dijkstra's shortest such path from the start to a node of the cell inside the goal square
is the guess: it lies in the start's cell and its every step heads where the controller
can contract. The robot's real path under a constant heading bends with the gradient, so
the guess is only a starting point; T-OPT's constraints decide feasibility.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from convnav.contraction import CurvatureCells, curvature_cells
from convnav.divergence import HeadingInterval, contracting_headings
from convnav.hill import Hill

FloatArray = NDArray[np.float64]
DEFAULT_MAP_SPACING = 0.02  # plan units
RING = 3  # moves to every lattice node up to 3 steps away in x and y with a direction of
# its own: 32 directions, at most ~18 degrees apart
MOVES = np.array([(dx, dy) for dx in range(-RING, RING + 1) for dy in range(-RING, RING + 1)
                  if (dx or dy) and math.gcd(dx, dy) == 1])


@dataclass(frozen=True)
class _Headings:
    """At a set of points: the gradient's angle and, for each power, the interval of
    contracting headings (eq. 13), computed once for all the moves that use them."""

    angle: FloatArray
    intervals: tuple[HeadingInterval, ...]

    @classmethod
    def at(cls, hill: Hill, pts: FloatArray, powers: tuple[float, ...]) -> _Headings:
        g = hill.gradient(pts)
        return cls(np.arctan2(g[..., 1], g[..., 0]),
                   tuple(contracting_headings(hill, pts, np.full(pts.shape[:-1], p))
                         for p in powers))

    def allows(self, k: int, idx: NDArray[np.int_], direction: FloatArray) -> NDArray:
        """Where heading along ``direction`` (world frame) contracts at points idx for
        power k."""
        iv = self.intervals[k]
        return HeadingInterval(iv.center[idx], iv.half_width[idx], iv.exists[idx]).contains(
            direction - self.angle[idx])


POWER_FRACTIONS = (0.25, 0.5, 0.75, 1.0)  # of the way from 1 to the bound, on the cell's side



def _number_nodes(mask: NDArray[np.bool_]
                  ) -> tuple[NDArray[np.int64], NDArray[np.intp], NDArray[np.intp]] | None:
    """(index, iy, ix): the lattice nodes where ``mask`` holds, numbered 0 .. n - 1 in
    index (-1 elsewhere), and their rows and columns; None when there are none."""
    iy, ix = np.nonzero(mask)
    if iy.size == 0:
        return None
    index = -np.ones(mask.shape, dtype=np.int64)
    index[iy, ix] = np.arange(iy.size)
    return index, iy, ix

def _lattice_moves(mask: NDArray[np.bool_], index: NDArray[np.int64], iy: NDArray[np.intp],
                   ix: NDArray[np.intp], moves: NDArray[np.int_]
                   ) -> Iterator[tuple[int, int, NDArray[np.intp], NDArray[np.int64]]]:
    """For each move (dx, dy): the numbered nodes (``_number_nodes``) whose move stays on
    the lattice and lands where ``mask`` holds, and the nodes it lands on."""
    ny, nx = mask.shape
    for dx, dy in moves:
        jx, jy = ix + dx, iy + dy
        ok = (jx >= 0) & (jx < nx) & (jy >= 0) & (jy < ny)
        ok[ok] = mask[jy[ok], jx[ok]]
        src = np.flatnonzero(ok)
        yield int(dx), int(dy), src, index[jy[src], jx[src]]


def _cell_powers(sign: int, lo: float, hi: float) -> tuple[float, ...]:
    """The powers a move may use in a cell of this sign: between 1 and the bound on the
    side Lemma 2 needs (the contracting interval's width varies with p)."""
    bound = lo if sign > 0 else hi
    return tuple(1.0 + f * (bound - 1.0) for f in POWER_FRACTIONS)


def _any_power(a: _Headings, ia: NDArray[np.int_], b: _Headings, ib: NDArray[np.int_],
               direction: FloatArray) -> NDArray:
    """Where one power contracts heading along ``direction`` at both a[ia] and b[ib]."""
    out = np.zeros(ia.shape[0], dtype=bool)
    for k in range(len(a.intervals)):
        out |= a.allows(k, ia, direction) & b.allows(k, ib, direction)
    return out


def cell_map_path(hill: Hill, start: ArrayLike, goal: ArrayLike, goal_half_width: float,
                  p_bounds: tuple[float, float], *, cells: CurvatureCells | None = None,
                  spacing: float = DEFAULT_MAP_SPACING) -> FloatArray | None:
    """The polyline (M, 2) from ``start`` to a point of the goal square (shrunk to 0.8 of
    its half width), inside the start's curvature cell, every step contracting; None when
    the start's cell is unresolved, needs a p outside the bounds, or no such path exists."""
    cells = cells or curvature_cells(hill)
    q0 = np.asarray(start, dtype=float).reshape(2)
    gl = np.asarray(goal, dtype=float).reshape(2)
    c0 = cells.cell_of(hill, q0)
    if c0 <= 0:
        return None
    sign = int(cells.cell_sign[c0])
    lo, hi = p_bounds
    if (sign > 0 and not lo < 1.0) or (sign < 0 and not hi > 1.0):
        return None
    powers = _cell_powers(sign, lo, hi)
    stride = max(1, round(spacing / cells.spacing))
    xs, ys = cells.x[::stride], cells.y[::stride]
    inside = cells.labels[::stride, ::stride] == c0
    numbered = _number_nodes(inside)
    if numbered is None:
        return None
    index, iy, ix = numbered
    n = iy.size
    pts = np.stack([xs[ix], ys[iy]], -1)
    heads = _Headings.at(hill, pts, powers)
    rows, cols, weights = [], [], []
    for _, _, src, dst in _lattice_moves(inside, index, iy, ix, MOVES):
        step = pts[dst] - pts[src]
        ang = np.arctan2(step[:, 1], step[:, 0])
        keep = _any_power(heads, src, heads, dst, ang)
        rows.append(src[keep])
        cols.append(dst[keep])
        weights.append(np.hypot(step[keep, 0], step[keep, 1]))
    # The start joins the lattice through nodes within 2.5 spacings that it can head to.
    near = np.flatnonzero(np.hypot(pts[:, 0] - q0[0], pts[:, 1] - q0[1])
                          < 2.5 * stride * cells.spacing)
    step = pts[near] - q0
    ang = np.arctan2(step[:, 1], step[:, 0])
    keep = (_any_power(_Headings.at(hill, q0[None], powers), np.zeros(near.size, dtype=int),
                       heads, near, ang) & (np.hypot(step[:, 0], step[:, 1]) > 0))
    rows.append(np.full(int(keep.sum()), n))
    cols.append(near[keep])
    weights.append(np.hypot(step[keep, 0], step[keep, 1]))
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(n + 1, n + 1)).tocsr()
    dist, pred = dijkstra(graph, directed=True, indices=n, return_predecessors=True)
    half = 0.8 * goal_half_width
    in_goal = np.flatnonzero((np.abs(pts[:, 0] - gl[0]) <= half)
                             & (np.abs(pts[:, 1] - gl[1]) <= half) & np.isfinite(dist[:n]))
    if in_goal.size == 0:
        return None
    node = int(in_goal[np.argmin(dist[in_goal])])
    path = []
    while node != n:
        path.append(pts[node])
        node = int(pred[node])
    return np.vstack([q0, *reversed(path)])


def resample_polyline(path: FloatArray, n: int) -> FloatArray:
    """n points equally spaced by arc length along the polyline ``path`` (M, 2)."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    target = np.linspace(0.0, arc[-1], n)
    return np.stack([np.interp(target, arc, path[:, 0]), np.interp(target, arc, path[:, 1])],
                    -1)


TERRAIN_SPACING = 0.025  # map units (1% of the paper map's smaller side)
TERRAIN_MARGIN = 0.15  # the path keeps this fraction of the slope window inside its bounds
# Points per lattice spacing at which a move's slope is checked: a ring of flat ground
# round a hilltop on the 180 m crop (pair 25 of the experiment's seed 0) lies between the
# ends and the middle of 2-step moves, so a midpoint check joined a start that no planner
# can leave at the planners' slope floor (B-RRT's 110000 nodes never left it).
MOVE_SAMPLES = 4
TERRAIN_MOVES = np.array([(dx, dy) for dx in range(-2, 3) for dy in range(-2, 3)
                          if (dx or dy) and math.gcd(dx, dy) == 1])


class TraversableGround:
    """The lattice of ``spacing`` over a hill's map thinned to ground whose slope |grad h|
    lies inside [floor, ceiling] with a margin, with the moves between its nodes; built
    once, it answers ``path`` and ``connects`` for any pair of points.

    A node is open where its slope lies inside the window shrunk by TERRAIN_MARGIN of its
    width on each side (in log slope when the ceiling is infinite: 1.5 x the floor), and a
    move (16 directions, up to 2 steps) is allowed when its midpoint is open too and its
    slope stays inside [floor, ceiling] itself at MOVE_SAMPLES points per spacing along it.
    A point joins the open nodes within 3 spacings of it that a straight line from it
    reaches under the same check. ``nodes`` is None when none is open."""

    def __init__(self, hill: Hill, floor: float, ceiling: float, *,
                 spacing: float = TERRAIN_SPACING) -> None:
        d = hill.domain
        xs = np.linspace(d.x_min, d.x_max, max(2, round((d.x_max - d.x_min) / spacing) + 1))
        ys = np.linspace(d.y_min, d.y_max, max(2, round((d.y_max - d.y_min) / spacing) + 1))
        lo, hi = _slope_window(floor, ceiling)

        def open_at(q: FloatArray) -> NDArray[np.bool_]:
            return _slope_within(hill, q, lo, hi)

        self.spacing = spacing
        grid = np.stack(np.meshgrid(xs, ys), axis=-1)  # (ny, nx, 2)
        ok = open_at(grid)
        numbered = _number_nodes(ok)
        self.nodes: FloatArray | None = None
        if numbered is None:
            return
        index, iy, ix = numbered
        self.nodes = grid[iy, ix]
        rows, cols, weights = [], [], []

        def drivable(q: FloatArray) -> NDArray[np.bool_]:
            return _slope_within(hill, q, floor, ceiling)

        self._drivable = drivable
        for dx, dy, src, dst in _lattice_moves(ok, index, iy, ix, TERRAIN_MOVES):
            keep = open_at(0.5 * (self.nodes[src] + self.nodes[dst]))
            # and drivable at MOVE_SAMPLES points per spacing along it: a band of flat
            # ground thinner than the lattice would otherwise be jumped
            k = MOVE_SAMPLES * max(abs(int(dx)), abs(int(dy)))
            for f in np.arange(1, k) / k:
                keep[keep] = drivable((1.0 - f) * self.nodes[src[keep]]
                                      + f * self.nodes[dst[keep]])
            rows.append(src[keep])
            cols.append(dst[keep])
            weights.append(np.full(int(keep.sum()), math.hypot(dx, dy) * spacing))
        self._edges = (np.concatenate(rows), np.concatenate(cols), np.concatenate(weights))
        n = iy.size
        moves = coo_matrix((self._edges[2], self._edges[:2]), shape=(n, n))
        self.part = connected_components(moves, directed=False)[1]  # the moves are symmetric

    def _near(self, q: FloatArray) -> tuple[NDArray[np.intp], FloatArray]:
        """The open nodes within 3 spacings of q that the straight line from q reaches
        over drivable ground (checked as the moves are), and their distances to it."""
        assert self.nodes is not None
        dist = np.hypot(self.nodes[:, 0] - q[0], self.nodes[:, 1] - q[1])
        near = np.flatnonzero(dist <= 3.0 * self.spacing)
        k = 3 * MOVE_SAMPLES
        keep = np.ones(near.size, dtype=bool)
        for f in np.arange(0, k) / k:  # q itself first
            keep[keep] = self._drivable((1.0 - f) * q + f * self.nodes[near[keep]])
        return near[keep], dist[near[keep]]

    def connects(self, start: ArrayLike, goal: ArrayLike) -> bool:
        """Whether a path over the open nodes joins ``start`` and ``goal`` (``path`` is not
        None), by the lattice's connected parts: no search."""
        if self.nodes is None:
            return False
        a = self._near(np.asarray(start, dtype=float).reshape(2))[0]
        b = self._near(np.asarray(goal, dtype=float).reshape(2))[0]
        return bool(np.intersect1d(self.part[a], self.part[b]).size)

    def path(self, start: ArrayLike, goal: ArrayLike) -> FloatArray | None:
        """The shortest polyline (M, 2) from ``start`` to ``goal`` over the open nodes
        (Dijkstra), or None when there is none."""
        if self.nodes is None:
            return None
        n = self.nodes.shape[0]
        rows, cols, weights = [self._edges[0]], [self._edges[1]], [self._edges[2]]
        ends = [np.asarray(start, dtype=float).reshape(2),
                np.asarray(goal, dtype=float).reshape(2)]
        for k, q in enumerate(ends):  # start: node n (edges out), goal: node n + 1 (edges in)
            near, dist = self._near(q)
            src, dst = ((np.full(near.size, n), near) if k == 0
                        else (near, np.full(near.size, n + 1)))
            rows.append(src)
            cols.append(dst)
            weights.append(np.maximum(dist, 1e-12))
        graph = coo_matrix((np.concatenate(weights),
                            (np.concatenate(rows), np.concatenate(cols))),
                           shape=(n + 2, n + 2)).tocsr()
        dist_to, pred = dijkstra(graph, directed=True, indices=n, return_predecessors=True)
        if not np.isfinite(dist_to[n + 1]):
            return None
        path = [ends[1]]
        node = int(pred[n + 1])
        while node != n:
            path.append(self.nodes[node])
            node = int(pred[node])
        path.append(ends[0])
        return np.vstack(path[::-1])


def traversable_path(hill: Hill, start: ArrayLike, goal: ArrayLike, floor: float,
                     ceiling: float, *, spacing: float = TERRAIN_SPACING) -> FloatArray | None:
    """The shortest polyline (M, 2) from ``start`` to ``goal`` over ground whose slope
    |grad h| stays inside [floor, ceiling] with a margin (``TraversableGround``), or None
    when there is none. T-OPT's guess on rough terrain, where the straight line crosses
    flat or steep ground; the optimizer's constraints decide feasibility."""
    return TraversableGround(hill, floor, ceiling, spacing=spacing).path(start, goal)


def _slope_within(hill: Hill, q: FloatArray, lo: float, hi: float) -> NDArray[np.bool_]:
    """Where |grad h| at the points q (..., 2) lies in [lo, hi]."""
    s = np.linalg.norm(hill.gradient(q), axis=-1)
    return (s >= lo) & (s <= hi)


def _slope_window(floor: float, ceiling: float) -> tuple[float, float]:
    """[floor, ceiling] shrunk by TERRAIN_MARGIN of its width at each side."""
    if not math.isfinite(ceiling) or ceiling <= 0.0:
        return (1.0 + 3.0 * TERRAIN_MARGIN) * floor, math.inf
    width = ceiling - floor
    return floor + TERRAIN_MARGIN * width, ceiling - TERRAIN_MARGIN * width
