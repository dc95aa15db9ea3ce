"""Opt-in compiled T-OPT: IPOPT's problem functions as C, compiled once per machine.

By default IPOPT evaluates the NLP's CasADi expressions in CasADi's virtual machine. With a
cache directory (``Topt(hill, codegen=DIR)`` or the environment variable
``CONVNAV_TOPT_CODEGEN=DIR``), the functions IPOPT calls (objective, constraints, their
derivatives and the Lagrangian's Hessian) are generated as C, compiled with the system's C
compiler (``$CC``, else ``cc``) and loaded from ``DIR/topt-<digest>.so``. The digest covers
the generated source, the compiler and its flags, so a library is reused exactly when it
would be rebuilt identically: across processes and runs, never across a changed problem.

Building is slow and happens once per problem shape and machine: m2's functions (14 MB of
C) took 72 s at -O1 on the 2-core development machine, the end-point objective's (58 MB)
more than 10 minutes. It is counted as build time, never as solve time. Measured gain on
30 pairs: m2's median solve 0.120 s -> 0.059 s, identical objectives.

A machine without a working compiler gets one warning and the interpreted functions
(the compiling and caching are ``convnav.ccache``'s).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import casadi as ca

from convnav.ccache import TOPT_ENV, CodegenWarning, cache_dir, compiled_library

__all__ = ["ENV", "FLAGS", "CodegenWarning", "codegen_dir", "compiled_nlpsol"]

ENV = TOPT_ENV
FLAGS = ("-O1", "-fPIC", "-shared")


def codegen_dir(explicit: str | Path | None) -> Path | None:
    """The cache directory: the explicit one, else $CONVNAV_TOPT_CODEGEN, else None (off)."""
    return cache_dir(explicit, ENV)


def compiled_nlpsol(name: str, nlp: dict[str, Any], options: dict[str, Any],
                    cache: Path) -> Any:
    """An IPOPT ``nlpsol`` for ``nlp`` whose functions come from a compiled library in
    ``cache`` (built now if missing); the interpreted solver, with a CodegenWarning, when
    the library cannot be built."""
    interpreted = ca.nlpsol(name, "ipopt", nlp, options)
    library = compiled_library(interpreted.generate_dependencies, "topt_nlp.c", "topt", cache,
                               FLAGS, "T-OPT")
    if library is None:
        return interpreted
    return ca.nlpsol(name, "ipopt", str(library), options)
