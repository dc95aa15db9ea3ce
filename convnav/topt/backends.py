"""The registry of T-OPT backends. Each solves the same ``ToptNlp``."""

from __future__ import annotations

from typing import TYPE_CHECKING

from convnav.topt.ipopt import solve_ipopt
from convnav.topt.scp import solve_scp
from convnav.topt.slsqp import solve_slsqp

if TYPE_CHECKING:
    from convnav.topt.solve import Backend

REGISTRY: dict[str, Backend] = {"ipopt": solve_ipopt, "scp": solve_scp,
                                 "slsqp": solve_slsqp}
