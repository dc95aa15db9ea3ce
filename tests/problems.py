"""Canonical problems reused by every test: hills, start/goal pairs, plans."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from convnav.hill import Domain, PaperHill
from convnav.plan import Plan, Segments
from validation.swarm import FAST_TIMESTEP_S, SwarmOptions, at_timestep

PAPER = PaperHill()


def fast_swarm(**changes: Any) -> SwarmOptions:
    """Swarm options at the 5 ms physics step (~3x faster than the default 1.25 ms, with
    its own calibration), for the suite's time budget; ``changes`` as for SwarmOptions."""
    return at_timestep(SwarmOptions(**changes), FAST_TIMESTEP_S)


FAST_FLAGS = ["--timestep", str(FAST_TIMESTEP_S)]  # the same on the command line

# Fixed start/goal pairs on the paper hill (plan units).
PAIRS = [
    ((-1.5, 0.3), (1.2, 2.0)),
    ((1.5, 0.2), (-1.0, 2.3)),
    ((0.0, 0.5), (0.4, 2.2)),
    ((-1.8, 2.0), (1.7, 1.0)),
]


class QuadraticHill:
    """h = 1/2 q^T A q + b^T q: with p = 0 the power controller's field is linear,
    f = alpha R(theta) (A q + b), so the flow and the particle ellipse are known exactly."""

    def __init__(self, a: ArrayLike, b: ArrayLike, domain: Domain | None = None) -> None:
        self.a = np.asarray(a, dtype=float)
        self.b = np.asarray(b, dtype=float)
        self._domain = domain or Domain(-10.0, 10.0, -10.0, 10.0)

    @property
    def domain(self) -> Domain:
        return self._domain

    def height(self, q: ArrayLike) -> np.ndarray:
        qa = np.asarray(q, dtype=float)
        return 0.5 * np.einsum("...i,ij,...j->...", qa, self.a, qa) + qa @ self.b

    def gradient(self, q: ArrayLike) -> np.ndarray:
        return np.asarray(q, dtype=float) @ self.a.T + self.b

    def hessian(self, q: ArrayLike) -> np.ndarray:
        qa = np.asarray(q, dtype=float)
        return np.broadcast_to(self.a, (*qa.shape[:-1], 2, 2)).copy()

    def third_derivatives(self, q: ArrayLike) -> np.ndarray:
        qa = np.asarray(q, dtype=float)
        return np.zeros((*qa.shape[:-1], 2, 2, 2))

    def spec(self) -> dict[str, Any]:
        return {"kind": "quadratic-test-only"}


def random_plan(
    rng: np.random.Generator, k: int = 6, start: tuple[float, float] = (-0.5, 0.8)
) -> Plan:
    """A random but tame plan on the paper hill: K segments, p in [0, 2], short moves."""
    return Plan(
        hill={"kind": "paper"},
        start=start,
        goal=(0.5, 1.5),
        segments=Segments(
            theta=rng.uniform(-np.pi, np.pi, k),
            p=rng.uniform(0.0, 2.0, k),
            alpha=rng.uniform(0.01, 0.05, k),
            duration=rng.uniform(0.5, 1.5, k),
        ),
    )


def example_plan_dict() -> dict[str, Any]:
    """The example of PLAN_FORMAT.md, as a fresh object."""
    return {
        "format": "convnav-plan/1",
        "hill": {"kind": "paper"},
        "start": [-1.5, 0.3],
        "goal": [1.2, 2.0],
        "goal_half_width": 0.05,
        "uncertainty_radius": 0.05,
        "segments": {
            "theta": [0.31, 0.29],
            "p": [1.7, 1.6],
            "alpha": [0.041, 0.043],
            "duration": [1.0, 1.0],
        },
        "waypoints": [[-1.5, 0.3], [-1.47, 0.34], [-1.44, 0.38]],
        "method": "m2",
        "meta": {},
    }
