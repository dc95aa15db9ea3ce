"""The random numbers of the RRT family's search: a seed or Generator taken as one, and the
draws of each iteration in blocks."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from convnav.errors import InvalidParameterError
from convnav.hill import Domain


def as_rng(seed: int | np.random.Generator | None) -> np.random.Generator:
    """``seed`` itself when it is a Generator, else a Generator seeded with it (an integer)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None or isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise InvalidParameterError(
            f"`seed` must be an integer or a numpy Generator, got {seed!r}")
    return np.random.default_rng(int(seed))


class Draws:
    """The random numbers of the search, drawn from the Generator in blocks (one call per
    block instead of four per iteration): a uniform u for goal sampling, the sample point,
    and the candidates' headings and powers."""

    BLOCK = 256

    def __init__(self, rng: np.random.Generator, dom: Domain, c: int, lo: float,
                 hi: float) -> None:
        self.rng, self.dom, self.c, self.lo, self.hi = rng, dom, c, lo, hi
        self.k = self.BLOCK

    def _refill(self) -> None:
        n, c, d = self.BLOCK, self.c, self.dom
        self.u = self.rng.random(n)
        self.samples = np.stack([self.rng.uniform(d.x_min, d.x_max, n),
                                 self.rng.uniform(d.y_min, d.y_max, n)], -1)
        self.theta = self.rng.uniform(-np.pi, np.pi, (n, c))
        self.powers = (self.rng.uniform(self.lo, self.hi, (n, c)) if self.hi > self.lo
                       else np.full((n, c), self.lo))
        self.k = 0

    def next(self) -> tuple[float, NDArray[np.float64], NDArray[np.float64],
                            NDArray[np.float64]]:
        """One iteration's (u, sample (2,), headings (c,), powers (c,))."""
        if self.k == self.BLOCK:
            self._refill()
        k = self.k
        self.k += 1
        return float(self.u[k]), self.samples[k], self.theta[k], self.powers[k]
