"""The waypoint grid shared by T-OPT and the straight-line baseline.

N waypoints q_0 .. q_{N-1} at a fixed time step dt [s] give N - 1 segments of duration dt.
The paper states neither N nor dt; the defaults here are convnav's documented choice (see
README, "Discretization").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from convnav.errors import InvalidParameterError

DEFAULT_WAYPOINTS = 50
DEFAULT_DT = 50.0


@dataclass(frozen=True)
class Discretization:
    """N waypoints (>= 2) at time step dt > 0 [s]."""

    n: int = DEFAULT_WAYPOINTS
    dt: float = DEFAULT_DT

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 2:
            raise InvalidParameterError(f"`n` (waypoints) must be an integer >= 2, got {self.n!r}")
        if not (isinstance(self.dt, int | float) and math.isfinite(self.dt) and self.dt > 0.0):
            raise InvalidParameterError(f"`dt` must be a finite number > 0, got {self.dt!r}")

    @property
    def segments(self) -> int:
        """N - 1."""
        return self.n - 1

    @property
    def horizon(self) -> float:
        """(N - 1) dt [s]."""
        return self.segments * self.dt
