"""What a kinematic simulation (``convnav.simulate``) reports: figures and paths.

Figures (PLAN_FORMAT.md): E_a = area(convex hull of the particles at the end) / (pi r^2);
E_m = max distance of a particle at the end from the nominal end / r; goal_reached: the
nominal end lies in the goal square. ``stalled`` lists the particles that stopped (on flat
ground, ``convnav.flat``, or at the edge of the map) and where.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.geometry import convex_hull_area

FloatArray = NDArray[np.float64]


def log_ratio(value: float) -> float:
    """log of a convergence ratio; -inf for 0 (a cloud collapsed to a point)."""
    return math.log(value) if value > 0.0 else -math.inf


class ConvergenceLogs:
    """log E_a and log E_m of a result that has E_a and E_m (kinematic or physics)."""

    E_a: float
    E_m: float

    @property
    def log_E_a(self) -> float:
        """log E_a (-inf when E_a = 0)."""
        return log_ratio(self.E_a)

    @property
    def log_E_m(self) -> float:
        """log E_m (-inf when E_m = 0)."""
        return log_ratio(self.E_m)


@dataclass(frozen=True)
class Stall:
    """A particle that stopped: its index (1 .. n), the time [s], the point (plan units)
    and why: ``flat`` (it reached flat ground, ``convnav.flat``) or ``off_map`` (it reached
    the edge of where the hill is known, ``convnav.simulate.reach``)."""

    particle: int
    time: float
    point: tuple[float, float]
    reason: str = "flat"


@dataclass(frozen=True)
class LinearizedPrediction:
    """First-order prediction from the state transition matrix Phi (2, 2) of the nominal.
    ``log_det``: log det(Phi) integrated as int tr J dt (Liouville), exact where the
    entries' determinant cancels to round-off; None: taken from the entries."""

    phi: FloatArray
    log_det: float | None = None

    @property
    def log_E_a(self) -> float:
        """log det(Phi) (-inf or NaN when taken from entries whose determinant is <= 0)."""
        if self.log_det is not None:
            return self.log_det
        d = float(np.linalg.det(self.phi))
        return math.log(d) if d > 0 else (-math.inf if d == 0 else math.nan)

    @property
    def E_a(self) -> float:
        """det(Phi): the predicted area ratio."""
        if self.log_det is not None:
            return math.exp(self.log_det)
        return float(np.linalg.det(self.phi))

    @property
    def E_m(self) -> float:
        """Largest singular value of Phi: the predicted max-distance ratio."""
        return float(np.linalg.svd(self.phi, compute_uv=False)[0])


@dataclass(frozen=True)
class Trajectories:
    """All paths at the integrator's accepted steps. T samples in total.

    ``time`` (T,) [s]; ``segment`` (T,) the segment each sample ends; ``nominal`` (T, 2);
    ``particles`` (T, n, 2); ``phi`` (T, 2, 2), the transition matrix along the nominal.
    """

    time: FloatArray
    segment: NDArray[np.int_]
    nominal: FloatArray
    particles: FloatArray
    phi: FloatArray


@dataclass(frozen=True)
class SimulationResult(ConvergenceLogs):
    """Outcome of :func:`simulate`. Positions in plan units."""

    E_a: float
    E_m: float
    goal_reached: bool
    end: FloatArray
    boundaries: FloatArray
    particle_starts: FloatArray
    particle_ends: FloatArray
    radius: float
    path_length: float
    linearized: LinearizedPrediction
    n_evaluations: int
    trajectories: Trajectories | None = None
    path_max_D_m: float = math.nan
    stalled: tuple[Stall, ...] = ()
    path_max_slope: float = math.nan
    path_contraction: str = "refuted"
    path_D_m_bound: float = math.nan

    @property
    def path_max_slope_deg(self) -> float:
        """The steepest slope the nominal path crosses (at the integrator's steps) [deg]."""
        return math.degrees(math.atan(self.path_max_slope))

    @property
    def path_contracting(self) -> bool:
        """D_m < 0 along the whole executed nominal path, proven between its samples
        (``convnav.pathcheck``): ``path_contraction`` is "proven"."""
        return self.path_contraction == "proven"


def circle_particles(center: NDArray[np.float64], radius: float, n: int) -> FloatArray:
    """n points evenly spaced on the circle of radius r around center, shape (n, 2)."""
    ang = 2.0 * np.pi * np.arange(n) / n
    return np.asarray(center, dtype=float) + radius * np.stack([np.cos(ang), np.sin(ang)], -1)


def convergence_ratios(nominal_end: ArrayLike, particle_ends: ArrayLike,
                       radius: float) -> tuple[float, float]:
    """(E_a, E_m): hull area of the particle ends over pi r^2, and their largest distance
    from the nominal end over r."""
    ends = np.asarray(particle_ends, dtype=float)
    e_a = convex_hull_area(ends) / (math.pi * radius * radius)
    e_m = float(np.max(np.linalg.norm(ends - np.asarray(nominal_end), axis=-1))) / radius
    return e_a, e_m
