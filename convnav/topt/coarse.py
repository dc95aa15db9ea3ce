"""T-OPT's grid on coarse rasters: more, shorter segments where a segment would span cells.

A segment holds one heading and power, and the ground under a grid hill changes from cell to
cell. On the topobathy DEM (2.4 km cells) the default grid's 49 segments span 0.55-1.4 cells
of a pair's straight line, and m1 planned exactly the first 10 pairs (seed 0) at or under
0.71 cells per segment (4 of them); the solutions of the rest were feasible at the NLP's RK4
substeps and not followed by the executed robot, and more substeps alone did not help (0 of
6). The crops' pairs span 0.26-0.8 cells per segment, and m1 plans 47-50 of their 50.

So on a grid hill that can be flat, a problem on the default grid whose straight line from
the start to the goal centre spans more than ``SEGMENT_CELLS`` (0.8, so that the crops'
pairs keep the default grid) cells per segment is solved on that grid split k-fold:
N - 1 = k (N0 - 1) segments of dt0 / k. The horizon is the same, and so are the velocities
and the balance of the cost's terms (the acceleration term |v_{i+1} - v_i|^2 of a split
segment is smaller, the change of velocity being spread over k segments). k is the
smallest that meets the bound, at most ``MAX_SPLIT`` (the NLP and its build grow with N:
m1's three shapes took 45 s to build at N = 99, 2 cores); beyond it the problem is solved
at k = MAX_SPLIT. A grid other than the default is kept unless
``ToptOptions.segment_cells`` is set; the plan's ``meta.options`` says which grid ran.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike

from convnav.discretization import MAX_WAYPOINTS, Discretization
from convnav.flat import planning_slope
from convnav.grid_hill import cell_side
from convnav.hill import Hill
from convnav.topt.problem import ToptOptions

SEGMENT_CELLS = 0.8
MAX_SPLIT = 4


def grid_split(hill: Hill, start: ArrayLike, goal: ArrayLike, options: ToptOptions) -> int:
    """k for this problem (module docstring); 1 where nothing is split: a hill that is not
    a grid or has no flat ground, ``options.segment_cells`` 0, or None (the default) with a
    grid other than the default one (a grid asked for is kept)."""
    side = cell_side(hill)
    cells = options.segment_cells
    if cells is None:
        cells = SEGMENT_CELLS if options.grid == Discretization() else 0.0
    if side is None or cells == 0.0 or not planning_slope(hill):
        return 1
    span = float(np.linalg.norm(np.subtract(goal, start, dtype=float)))
    need = span / (cells * side * options.grid.segments)
    most = min(MAX_SPLIT, (MAX_WAYPOINTS - 1) // options.grid.segments)  # >= 1
    return int(min(max(math.ceil(need), 1), most))


def split_grid(hill: Hill, start: ArrayLike, goal: ArrayLike,
               options: ToptOptions) -> ToptOptions:
    """``options`` on the grid this problem is solved on, with ``segment_cells`` 0 so that
    splitting again changes nothing. ``hill``, ``start`` and ``goal`` are in the same
    units (the user's plan units)."""
    k = grid_split(hill, start, goal, options)
    if k == 1:
        return options if options.segment_cells == 0.0 else replace(options, segment_cells=0.0)
    grid = Discretization(k * options.grid.segments + 1, options.grid.dt / k)
    return replace(options, grid=grid, segment_cells=0.0)
