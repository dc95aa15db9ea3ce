"""Where a simulated robot stops: flat ground and the edge of the map (``convnav.simulate``).

The integrator's terminal events find the moment a moving robot reaches ground flatter than
the hill's threshold (``convnav.flat``) or the edge of ``reach(hill)``; the stop functions
then halt that robot (a particle is named in ``stalled``; the nominal robot is a
SimulationError naming the point).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from convnav.errors import SimulationError
from convnav.hill import Domain, Hill
from convnav.simresult import Stall

FloatArray = NDArray[np.float64]

class GradientMemo:
    """What the events need from the right-hand side's latest evaluation, with the state it
    was taken at: every robot's gradient (the numpy path), or, over the moving robots, the
    least |grad h|^2 and the least distance to the edge of ``reach`` (the compiled one).
    The integrator (Dormand-Prince, first same as last) evaluates the right-hand side at
    each accepted step's end before its events look there, so the events read these instead
    of evaluating the hill again (a quarter of the evaluations on a grid hill)."""

    __slots__ = ("g", "gap", "key", "least", "t")

    def __init__(self) -> None:
        self.keep(math.nan, np.empty(0))

    def keep(self, t: float, z: FloatArray, g: FloatArray | None = None,
             least: float = math.nan, gap: float = math.nan) -> None:
        """Keep what was taken at (t, z) (z is compared by its bytes)."""
        self.t, self.key, self.g, self.least, self.gap = t, z.tobytes(), g, least, gap

    def _here(self, t: float, z: FloatArray) -> bool:
        return t == self.t and z.tobytes() == self.key

    def least_g2(self, t: float, z: FloatArray, moving: NDArray[np.bool_]) -> float | None:
        """The least |grad h|^2 over the moving robots when kept at exactly (t, z), else
        None."""
        if not self._here(t, z):
            return None
        if self.g is None:
            return self.least
        g = self.g[moving]
        return float(np.min(np.sum(g * g, axis=-1)))

    def least_gap(self, t: float, z: FloatArray) -> float | None:
        """The least distance of a moving robot to the edge, when kept at exactly (t, z) by
        the compiled right-hand side; else None."""
        return self.gap if self.g is None and self._here(t, z) else None


def flat_event(hill: Hill, npos: int, slope: float, moving: NDArray[np.bool_],
               memo: GradientMemo | None = None) -> Callable[[float, FloatArray], float]:
    """Terminal event: the smallest |grad h|^2 - slope^2 over the moving robots. ``memo``:
    the right-hand side's, used where it was taken at this very state."""
    def flat(t: float, z: FloatArray) -> float:
        least = None if memo is None else memo.least_g2(t, z, moving)
        if least is None:
            g = hill.gradient(z[:npos].reshape(-1, 2)[moving])
            least = float(np.min(np.sum(g * g, axis=-1)))
        return least - slope * slope

    flat.terminal = True  # type: ignore[attr-defined]
    flat.direction = -1  # type: ignore[attr-defined]
    return flat


REACH_FRACTION = 0.25


def reach(hill: Hill) -> Domain:
    """Where the simulated robots may go: the hill's domain grown on every side by
    ``hill.reach_fraction`` (default 25%) of its smaller side (0.625 plan units on the
    paper's map). Particle clouds of plans that hug the map's edge legitimately spill over
    it; a particle that reaches this edge stops there (``stalled``, reason ``off_map``),
    and the nominal robot reaching it ends the simulation (the plan does not stay on its
    map). A DEM has no data beyond its edge, so its reach is its domain (fraction 0)."""
    d = hill.domain
    m = getattr(hill, "reach_fraction", REACH_FRACTION) * min(d.x_max - d.x_min,
                                                              d.y_max - d.y_min)
    return Domain(d.x_min - m, d.x_max + m, d.y_min - m, d.y_max + m)


def point_text(q: FloatArray) -> str:
    """A point (2,) as "(x, y)" for error messages."""
    return f"({float(q[0]):.6g}, {float(q[1]):.6g})"


def inside_margins(reach: Domain, pos: FloatArray) -> FloatArray:
    """Per point (m, 2): the distance to the nearest edge of ``reach``, < 0 outside."""
    return np.minimum(np.minimum(pos[:, 0] - reach.x_min, reach.x_max - pos[:, 0]),
                      np.minimum(pos[:, 1] - reach.y_min, reach.y_max - pos[:, 1]))


def leave_event(reach: Domain, npos: int, moving: NDArray[np.bool_],
                memo: GradientMemo | None = None) -> Callable[[float, FloatArray], float]:
    """Terminal event: the smallest distance of a moving robot to the edge of ``reach``
    (``memo``'s where the compiled right-hand side kept it at this very state)."""
    def leave(t: float, z: FloatArray) -> float:
        gap = None if memo is None else memo.least_gap(t, z)
        if gap is None:
            gap = float(np.min(inside_margins(reach, z[:npos].reshape(-1, 2)[moving])))
        return gap

    leave.terminal = True  # type: ignore[attr-defined]
    leave.direction = -1  # type: ignore[attr-defined]
    return leave


def stop_flat(hill: Hill, y: FloatArray, npos: int, slope: float,
               moving: NDArray[np.bool_], stalls: list[Stall], k: int, t: float) -> None:
    """At a flat-ground event: stop the robots that reached it (the one the event found,
    and any other on flat ground); the nominal among them is a SimulationError."""
    pos = y[:npos].reshape(-1, 2)
    g2 = np.sum(hill.gradient(pos) ** 2, axis=-1)
    live = np.flatnonzero(moving)
    hit = live[g2[live] <= slope * slope * (1.0 + 1e-6)]
    if hit.size == 0:
        hit = live[[int(np.argmin(g2[live]))]]
    if 0 in hit:
        raise SimulationError(
            f"segment {k}: the nominal robot reaches flat ground at {point_text(pos[0])}, "
            f"t = {t:.6g} s (|grad h| = {math.sqrt(g2[0]):.3g} < {slope:.3g}, "
            "convnav.flat): the plan crosses ground too flat to steer by")
    for i in hit:
        moving[i] = False
        stalls.append(Stall(int(i), t, (float(pos[i, 0]), float(pos[i, 1]))))


def stop_off_map(where: Domain, y: FloatArray, npos: int, moving: NDArray[np.bool_],
                  stalls: list[Stall], k: int, t: float) -> None:
    """At a leave event: stop the robot that reached the edge of the map; the nominal is a
    SimulationError (the plan does not stay on its map)."""
    pos = y[:npos].reshape(-1, 2)
    live = np.flatnonzero(moving)
    j = int(live[np.argmin(inside_margins(where, pos[live]))])
    if j == 0:
        raise SimulationError(f"segment {k}: the nominal robot leaves the hill's domain at "
                              f"{point_text(pos[0])}, t = {t:.6g} s (the plan does not stay "
                              "on its map)")
    moving[j] = False
    stalls.append(Stall(j, t, (float(pos[j, 0]), float(pos[j, 1])), "off_map"))
