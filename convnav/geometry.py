"""Small planar geometry helpers: convex hull area and path length."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def convex_hull_area(points: ArrayLike) -> float:
    """Area of the convex hull of points (n, 2); 0 for fewer than 3 or collinear points.

    Andrew's monotone chain, then the shoelace formula. No Qhull, so degenerate clouds
    (all particles collapsed onto a line) give 0 rather than an exception.
    """
    pts = np.unique(np.asarray(points, dtype=float).reshape(-1, 2), axis=0)
    if pts.shape[0] < 3:
        return 0.0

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
    hull = np.array(lower[:-1] + upper[:-1])
    if hull.shape[0] < 3:
        return 0.0
    x, y = hull[:, 0], hull[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def polyline_length(points: ArrayLike) -> float:
    """Sum of the segment lengths of a polyline (m, 2)."""
    pts = np.asarray(points, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=-1)))
