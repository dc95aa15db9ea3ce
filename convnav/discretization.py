"""The waypoint grid shared by T-OPT and the straight-line baseline.

N waypoints q_0 .. q_{N-1} at a fixed time step dt [s] give N - 1 segments of duration dt.
The paper states neither N nor dt; the defaults here are convnav's documented choice (see
docs/definitions.md, "Discretization").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from convnav.errors import InvalidParameterError

DEFAULT_WAYPOINTS = 50
DEFAULT_DT = 50.0
MAX_WAYPOINTS = 2000  # a real grid has tens to hundreds; the NLP grows with N
MAX_DT = 1e6  # seconds; plans run at ~1e-3 plan units / s, so a step is ~50 s


@dataclass(frozen=True)
class Discretization:
    """N waypoints (>= 2) at time step dt > 0 [s]."""

    n: int = DEFAULT_WAYPOINTS
    dt: float = DEFAULT_DT

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, int) or not (
                2 <= self.n <= MAX_WAYPOINTS):
            raise InvalidParameterError(
                f"`n` (waypoints) must be an integer in [2, {MAX_WAYPOINTS}], got {self.n!r}")
        if not (isinstance(self.dt, int | float) and math.isfinite(self.dt)
                and 0.0 < self.dt <= MAX_DT):
            raise InvalidParameterError(
                f"`dt` must be a finite number in (0, {MAX_DT:g}] s, got {self.dt!r}")

    @property
    def segments(self) -> int:
        """N - 1."""
        return self.n - 1

    @property
    def horizon(self) -> float:
        """(N - 1) dt [s]."""
        return self.segments * self.dt
