"""Small planar geometry helpers: convex hull, its area, path length."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def convex_hull(points: ArrayLike) -> np.ndarray:
    """Vertices (k, 2) of the convex hull of points (n, 2), counter-clockwise, collinear
    points dropped; fewer than 3 rows for degenerate clouds.

    Andrew's monotone chain. No Qhull, so degenerate clouds (all particles collapsed onto a
    line) give a degenerate hull rather than an exception.
    """
    pts = np.unique(np.asarray(points, dtype=float).reshape(-1, 2), axis=0)
    if pts.shape[0] < 3:
        return pts

    def half(seq: np.ndarray) -> list[np.ndarray]:
        out: list[np.ndarray] = []
        for pt in seq:
            while len(out) >= 2:
                o, a = out[-2], out[-1]
                if (a[0] - o[0]) * (pt[1] - o[1]) - (a[1] - o[1]) * (pt[0] - o[0]) > 0.0:
                    break
                out.pop()
            out.append(pt)
        return out

    lower = half(pts)
    upper = half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def polygon_area(vertices: ArrayLike) -> float:
    """Shoelace area of a polygon given by its vertices (k, 2) in order; 0 for k < 3."""
    v = np.asarray(vertices, dtype=float).reshape(-1, 2)
    if v.shape[0] < 3:
        return 0.0
    x, y = v[:, 0], v[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def convex_hull_area(points: ArrayLike) -> float:
    """Area of the convex hull of points (n, 2); 0 for fewer than 3 or collinear points."""
    return polygon_area(convex_hull(points))


def polyline_length(points: ArrayLike) -> float:
    """Sum of the segment lengths of a polyline (m, 2)."""
    pts = np.asarray(points, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=-1)))
