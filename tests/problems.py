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


def small_dem_heights() -> np.ndarray:
    """A small DEM (25 x 25 cells of 2 m, heights in metres, first row north): a plane
    rising 10 deg to the east and 6 deg to the north, a saddle near (24, 36) m and a flat
    floor (a level basin) around (8, 8) m."""
    y, x = np.mgrid[0:25, 0:25] * 2.0
    h = 0.18 * x + 0.10 * y + 0.004 * ((x - 24) ** 2 - (y - 36) ** 2) * np.exp(
        -((x - 24) ** 2 + (y - 36) ** 2) / 200.0)
    floor = np.exp(-((x - 8) ** 2 + (y - 8) ** 2) / 30.0)
    h = h * (1 - floor) + (0.18 * 8 + 0.10 * 8) * floor
    return np.round(h[::-1], 3)  # north first, as rasters are stored; centimetre steps


def write_small_dem(folder: Any) -> Any:
    """The small DEM as folder/dem.npy and its spec folder/hill.json; returns the spec's
    path."""
    import json
    from pathlib import Path

    d = Path(folder)
    np.save(d / "dem.npy", small_dem_heights())
    (d / "hill.json").write_text(json.dumps({"kind": "dem", "path": "dem.npy", "cell_m": 2.0}))
    return d / "hill.json"
