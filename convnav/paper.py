"""The paper's Tables 1 and 2 (cleaned, as in ../shared/paper/), printed beside our figures.

Each row: success S [%], log E_a (mean, sd), log E_m (mean, sd), J_accel (mean, sd) and
planning time T [s] (mean, sd), measured by the authors in MATLAB.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PaperRow:
    """One row of the paper's Table 1: (mean, sd) pairs where the paper gives both."""

    method: str
    p: str
    success: float
    log_ea: tuple[float, float]
    log_em: tuple[float, float]
    j_accel: tuple[float, float]
    time_s: tuple[float, float]


TABLE1: dict[str, PaperRow] = {
    "m1": PaperRow("T-OPT shortest", "1", 100, (0.09, 1.12), (0.685, 0.686), (0.406, 0.325),
                   (0.741, 0.478)),
    "m2": PaperRow("T-OPT uncon", "[0,2]", 100, (-3.26, 2.66), (0.425, 0.736), (5.89, 2.66),
                   (219, 37.8)),
    "m3": PaperRow("B-RRT", "[0,2]", 96.5, (-3.03, 1.67), (-0.00146, 0.170), (31.8, 7.62),
                   (73, 108)),
    "m4": PaperRow("B-RRT*", "[0,2]", 94, (-3.08, 1.55), (0.133, 0.243), (7.96, 1.79),
                   (181, 259)),
    "m5": PaperRow("T-OPT Dm<0", "[0,2]", 4.5, (-5.17, 1.52), (-0.221, 0.167), (76.3, 95.8),
                   (244, 81.3)),
    "m6": PaperRow("CR-RRT Dm<0", "[0,2]", 7.5, (-1.78, 1.89), (-0.124, 0.116), (20, 10.4),
                   (32.3, 65)),
    "m7": PaperRow("CR-RRT* Dm<0", "[0,2]", 1, (-0.20, 0.13), (-0.005, 0.033), (5.55, 2.63),
                   (2160, 3060)),
    "m8": PaperRow("T-OPT Da<0", "[0,2]", 92.5, (-4.2, 1.67), (0.0633, 0.168), (6.52, 3.28),
                   (714, 440)),
    "m9": PaperRow("T-OPT Da<0", "1", 84, (-3.06, 1.74), (0.0921, 0.156), (6.37, 12.7),
                   (121, 35.5)),
    "m10": PaperRow("CR-RRT Da<0", "[0,2]", 93, (-3.17, 1.69), (-0.0176, 0.174), (29.2, 8.28),
                    (96.6, 151)),
    "m11": PaperRow("CR-RRT* Da<0", "[0,2]", 83.5, (-3.01, 1.5), (0.028, 0.278), (9.2, 2.27),
                    (708, 939)),
}


# The paper's Table 2: share of trials in which the row method's E_a is smaller than the
# column method's, rows and columns in this order.
TABLE2_ORDER = ("m8", "m2", "m4", "m9", "m11", "m10", "m3")  # the paper's Table 2 rows
PAPER_TABLE2 = {
    "m8": (0, 0.66, 0.67, 0.9, 0.73, 0.67, 0.72),
    "m2": (0.34, 0, 0.6, 0.72, 0.63, 0.6, 0.63),
    "m4": (0.33, 0.4, 0, 0.5, 0.66, 0.64, 0.64),
    "m9": (0.099, 0.28, 0.5, 0, 0.59, 0.57, 0.57),
    "m11": (0.27, 0.37, 0.34, 0.41, 0, 0.51, 0.53),
    "m10": (0.33, 0.4, 0.36, 0.43, 0.49, 0, 0.57),
    "m3": (0.28, 0.37, 0.36, 0.42, 0.47, 0.43, 0),
}


def mean_sd(values: Sequence[float]) -> str:
    """Table 1's cell format: mean ± one standard deviation, or n/a when empty."""
    return f"{np.mean(values):+.3f} ± {np.std(values):.3f}" if len(values) else "n/a"
