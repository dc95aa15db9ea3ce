"""CasADi functions compiled to C once per machine and kept in a cache directory.

Shared by compiled T-OPT (``convnav.topt.codegen``) and the compiled RRT kernels
(``convnav.planners.compiled``). A library is named ``<prefix>-<digest>.so``; the digest
covers the generated source, the compiler, its flags and the CasADi version, so a library
is reused exactly when it would be rebuilt identically. It is compiled in a temporary
folder and renamed into the cache in one step, so another process never loads half a
library. Failures are never fatal: the caller gets None, with one CodegenWarning, and goes
on with CasADi's interpreted functions.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import casadi as ca

COMPILE_TIMEOUT_S = 3600.0


class CodegenWarning(UserWarning):
    """Compiled functions were asked for but could not be built; the interpreted ones are
    used instead."""


def cache_dir(explicit: str | Path | None, env: str) -> Path | None:
    """The cache directory: the explicit one, else $``env``, else None (off)."""
    chosen = explicit if explicit is not None else os.environ.get(env) or None
    return Path(chosen).expanduser() if chosen is not None else None


def compiler_name() -> str:
    """The C compiler asked for: ``$CC``, else ``cc``."""
    return os.environ.get("CC") or "cc"


def compiled_library(write_source: Callable[[str], object], source_name: str, prefix: str,
                     cache: Path, flags: Sequence[str], what: str) -> Path | None:
    """The library built from the C that ``write_source(source_name)`` writes into the
    current folder, from ``cache`` or compiled into it now; None, with a CodegenWarning
    that starts with ``what``, when there is no compiler or the build fails."""
    cc = shutil.which(compiler_name())
    if cc is None:
        warnings.warn(f"{what} code generation: no C compiler ({compiler_name()}) found; "
                      "using the interpreted functions", CodegenWarning, stacklevel=3)
        return None
    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):
        write_source(source_name)
        source = Path(tmp, source_name).read_bytes()
        digest = hashlib.sha256(source + "\0".join([cc, *flags, ca.CasadiMeta.version()])
                                .encode()).hexdigest()[:20]
        library = cache / f"{prefix}-{digest}.so"
        if library.is_file():
            return library
        try:
            cache.mkdir(parents=True, exist_ok=True)
            partial = Path(tmp, library.name)
            subprocess.run([cc, *flags, source_name, "-o", str(partial)], check=True,
                           capture_output=True, timeout=COMPILE_TIMEOUT_S)
            # a name of our own in the cache, then one rename: never half a library
            staged = cache / f".{library.name}.{os.getpid()}.tmp"
            shutil.copyfile(partial, staged)
            os.replace(staged, library)
        except (OSError, subprocess.SubprocessError) as exc:
            stderr = getattr(exc, "stderr", None) or b""
            why = (stderr.decode(errors="replace").strip().splitlines() or [str(exc)])[-1]
            warnings.warn(f"{what} code generation failed ({why}); using the interpreted "
                          "functions", CodegenWarning, stacklevel=3)
            return None
    return library
