"""The registry of T-OPT backends, by name. Each solves the same ``ToptNlp``."""

from __future__ import annotations

from convnav.topt.backend import Backend
from convnav.topt.ipopt import solve_ipopt
from convnav.topt.scp import solve_scp
from convnav.topt.slsqp import solve_slsqp

REGISTRY: dict[str, Backend] = {"ipopt": solve_ipopt, "scp": solve_scp,
                                "slsqp": solve_slsqp}
