"""Seeded random start/goal pairs, drawn uniformly on a hill's domain (paper sec. 3.1).

Every benchmark and the experiment use these, so that comparisons between methods are
paired: the same seed gives the same pairs everywhere.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from convnav.hill import Hill


def random_pairs(hill: Hill, n: int, seed: int = 0) -> NDArray[np.float64]:
    """n (start, goal) pairs, shape (n, 2, 2): [i, 0] is start i, [i, 1] its goal."""
    rng = np.random.default_rng(seed)
    pts = hill.domain.sample(rng, 2 * n)
    return pts.reshape(n, 2, 2)
