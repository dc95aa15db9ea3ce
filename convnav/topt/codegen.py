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

A machine without a working compiler gets one warning and the interpreted functions.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path
from typing import Any

import casadi as ca

ENV = "CONVNAV_TOPT_CODEGEN"
FLAGS = ("-O1", "-fPIC", "-shared")
COMPILE_TIMEOUT_S = 3600.0


class CodegenWarning(UserWarning):
    """Compiled T-OPT was asked for but could not be built; the solve goes on without it."""


def codegen_dir(explicit: str | Path | None) -> Path | None:
    """The cache directory: the explicit one, else $CONVNAV_TOPT_CODEGEN, else None (off)."""
    chosen = explicit if explicit is not None else os.environ.get(ENV) or None
    return Path(chosen).expanduser() if chosen is not None else None


def _compiler() -> str | None:
    cc = os.environ.get("CC") or "cc"
    return shutil.which(cc)


def compiled_nlpsol(name: str, nlp: dict[str, Any], options: dict[str, Any],
                    cache: Path) -> Any:
    """An IPOPT ``nlpsol`` for ``nlp`` whose functions come from a compiled library in
    ``cache`` (built now if missing); the interpreted solver, with a CodegenWarning, when
    the library cannot be built."""
    interpreted = ca.nlpsol(name, "ipopt", nlp, options)
    cc = _compiler()
    if cc is None:
        warnings.warn(f"T-OPT code generation: no C compiler ({os.environ.get('CC') or 'cc'}) "
                      "found; solving with the interpreted functions", CodegenWarning,
                      stacklevel=2)
        return interpreted
    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):
        interpreted.generate_dependencies("topt_nlp.c")
        source = Path(tmp, "topt_nlp.c").read_bytes()
        digest = hashlib.sha256(source + "\0".join([cc, *FLAGS, ca.CasadiMeta.version()])
                                .encode()).hexdigest()[:20]
        library = cache / f"topt-{digest}.so"
        if not library.is_file():
            try:
                cache.mkdir(parents=True, exist_ok=True)
                partial = Path(tmp, library.name)
                subprocess.run([cc, *FLAGS, "topt_nlp.c", "-o", str(partial)], check=True,
                               capture_output=True, timeout=COMPILE_TIMEOUT_S)
                # a name of our own in the cache, then one rename: never half a library
                staged = cache / f".{library.name}.{os.getpid()}.tmp"
                shutil.copyfile(partial, staged)
                os.replace(staged, library)
            except (OSError, subprocess.SubprocessError) as exc:
                stderr = getattr(exc, "stderr", None) or b""
                why = (stderr.decode(errors="replace").strip().splitlines() or [str(exc)])[-1]
                warnings.warn(f"T-OPT code generation failed ({why}); solving with the "
                              "interpreted functions", CodegenWarning, stacklevel=2)
                return interpreted
    return ca.nlpsol(name, "ipopt", str(library), options)
