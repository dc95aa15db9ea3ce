"""The registry of T-OPT backends, by name. Each solves the same ``ToptNlp``.

``scp`` imports cvxpy (about a third of a second) only when it is used.
"""

from __future__ import annotations

from typing import Any

from convnav.errors import InvalidParameterError
from convnav.topt.backend import Backend, BackendOutput
from convnav.topt.ipopt import solve_ipopt
from convnav.topt.slsqp import solve_slsqp


def solve_scp(*args: Any) -> BackendOutput:
    """Sequential convex programming (``convnav.topt.scp``), imported on first use."""
    try:
        import cvxpy  # noqa: F401
    except ImportError:
        raise InvalidParameterError(
            "backend: scp needs cvxpy, which is not installed (pip install 'convnav[scp]')"
        ) from None
    from convnav.topt.scp import solve_scp as run

    return run(*args)


REGISTRY: dict[str, Backend] = {"ipopt": solve_ipopt, "scp": solve_scp,
                                "slsqp": solve_slsqp}
