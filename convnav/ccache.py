"""Generated C compiled once per machine and kept in a cache directory.

Shared by compiled T-OPT (``convnav.topt.codegen``), the compiled RRT kernels
(``convnav.planners.compiled``), both CasADi's generated code, and the compiled grid-hill
spline (``convnav.cspline``, a small hand-written loop). A library is named
``<prefix>-<digest>.so``; the digest covers the source, the compiler, its flags and the
CasADi version, so a library is reused exactly when it would be rebuilt identically. It
is compiled in a temporary folder and renamed into the cache in one step, so another
process never loads half a library.

Trust rule: a shared library runs code when it is loaded, so only a library that is
provably this user's own build is ever loaded.

* The cache directory must be a real directory (not a symbolic link) owned by the user
  and writable by nobody else (no group or world write bit). One that exists and is not
  is refused with :class:`CacheTrustError` (one line, exit 2 on the command line); one
  that does not exist is created with mode 700.
* Every library is written together with a manifest ``<library>.sha256`` holding its
  SHA-256. A library is loaded only when it and its manifest are regular files owned by
  the user, writable by nobody else, and the library's content hashes to the manifest.
  On any mismatch (a planted, truncated, empty or foreign file) it is rebuilt, with one
  CodegenWarning saying why; when the rebuild fails too, the caller gets None and goes
  on with CasADi's interpreted functions.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import stat
import subprocess
import tempfile
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

from convnav.atomic import file_sha256
from convnav.errors import ConvnavError

COMPILE_TIMEOUT_S = 3600.0
TOPT_ENV = "CONVNAV_TOPT_CODEGEN"
RRT_ENV = "CONVNAV_RRT_CODEGEN"
SPLINE_ENV = "CONVNAV_SPLINE_CODEGEN"
MANIFEST_SUFFIX = ".sha256"
MAX_LIBRARY_BYTES = 2 * 2**30


class CodegenWarning(UserWarning):
    """Compiled functions were asked for but could not be built; the interpreted ones are
    used instead."""


class CacheTrustError(ConvnavError):
    """A compile cache directory that another user could write to (or that is not ours)."""


def _not_ours(st: os.stat_result) -> str | None:
    """Why a file or directory with this status may hold someone else's bytes, or None."""
    if st.st_uid != os.geteuid():
        return f"owned by uid {st.st_uid}, not by this user ({os.geteuid()})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"writable by other users (mode {stat.S_IMODE(st.st_mode):03o})"
    return None


def check_cache_dir(path: Path, env: str) -> Path:
    """``path`` if it may hold code for this user: absent (it will be created with mode
    700) or a directory of this user's that nobody else can write; CacheTrustError
    naming ``env`` otherwise."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return path
    except OSError as exc:
        raise CacheTrustError(f"{env} {path}: {exc.strerror or exc}") from None
    if stat.S_ISLNK(st.st_mode):
        raise CacheTrustError(f"{env} {path} is a symbolic link; give the cache directory "
                              "itself (compiled code is only loaded from a directory of "
                              "your own)")
    if not stat.S_ISDIR(st.st_mode):
        raise CacheTrustError(f"{env} {path} is not a directory")
    why = _not_ours(st)
    if why is not None:
        raise CacheTrustError(f"{env} {path} is {why}: compiled code is only loaded from a "
                              "directory of your own that nobody else can write (chmod 700)")
    return path


OFF = ("", "off")  # what $CONVNAV_*_CODEGEN may be set to for "no compiled code"


def cache_dir(explicit: str | Path | None, env: str) -> Path | None:
    """The cache directory, absolute and checked (``check_cache_dir``): the explicit one,
    else $``env``, else None (off; also for $``env`` set to "" or "off")."""
    chosen = explicit if explicit is not None else os.environ.get(env)
    if chosen is None or (isinstance(chosen, str) and chosen.strip().lower() in OFF):
        return None
    return check_cache_dir(Path(chosen).expanduser().absolute(), env)


def default_cache_dir() -> Path | None:
    """Where a cache that is on by default lives: ``$XDG_CACHE_HOME/convnav`` (an absolute
    path), else ``~/.cache/convnav``; None without a home directory."""
    base = os.environ.get("XDG_CACHE_HOME", "")
    if os.path.isabs(base):
        return Path(base, "convnav")
    try:
        return Path.home() / ".cache" / "convnav"
    except (RuntimeError, KeyError):
        return None


def check_cache_environment() -> None:
    """Refuse, before any work, a compile cache named by the environment
    ($CONVNAV_TOPT_CODEGEN, $CONVNAV_RRT_CODEGEN, $CONVNAV_SPLINE_CODEGEN) that may hold
    someone else's code."""
    for env in (TOPT_ENV, RRT_ENV, SPLINE_ENV):
        cache_dir(None, env)


def compiler_name() -> str:
    """The C compiler asked for: ``$CC``, else ``cc``."""
    return os.environ.get("CC") or "cc"


def _trusted_file(path: Path) -> str | None:
    """Why the file at ``path`` cannot be trusted, or None when it can (it may be absent:
    then the reason says so)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return "missing"
    except OSError as exc:
        return str(exc.strerror or exc)
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file"
    if st.st_size == 0:
        return "empty"
    if st.st_size > MAX_LIBRARY_BYTES:
        return f"{st.st_size} bytes"
    return _not_ours(st)


def verified_library(library: Path) -> str | None:
    """Why ``library`` must not be loaded, or None when it is provably this user's build:
    it and its manifest are regular files of this user's that nobody else can write, and
    its SHA-256 is the manifest's."""
    manifest = library.with_name(library.name + MANIFEST_SUFFIX)
    for what, path in (("library", library), ("manifest", manifest)):
        why = _trusted_file(path)
        if why is not None:
            return f"its {what} is {why}"
    try:
        expected = manifest.read_text(encoding="ascii").strip()
        actual = file_sha256(library)
    except (OSError, UnicodeDecodeError) as exc:
        return f"it cannot be read ({exc})"
    if actual != expected:
        return "its content does not match its manifest"
    return None


def _install(partial: Path, library: Path) -> None:
    """Copy the built ``partial`` into the cache as ``library`` with its manifest, each
    under a private name first and renamed into place (manifest last)."""
    digest = file_sha256(partial)
    tag = f"{os.getpid()}.tmp"
    staged = library.with_name(f".{library.name}.{tag}")
    shutil.copyfile(partial, staged)
    os.chmod(staged, 0o700)
    os.replace(staged, library)
    staged_manifest = library.with_name(f".{library.name}{MANIFEST_SUFFIX}.{tag}")
    staged_manifest.write_text(digest + "\n", encoding="ascii")
    os.chmod(staged_manifest, 0o600)
    os.replace(staged_manifest, library.with_name(library.name + MANIFEST_SUFFIX))


def compiled_library(write_source: Callable[[str], object], source_name: str, prefix: str,
                     cache: Path, flags: Sequence[str], what: str) -> Path | None:
    """The library built from the C that ``write_source(source_name)`` writes into the
    current folder: from ``cache`` when it passes ``verified_library``, else compiled into
    it now; None, with a CodegenWarning that starts with ``what``, when there is no
    compiler or the build fails."""
    import casadi as ca

    cc = shutil.which(compiler_name())
    if cc is None:
        warnings.warn(f"{what} code generation: no C compiler ({compiler_name()}) found; "
                      "using the interpreted functions", CodegenWarning, stacklevel=3)
        return None
    cache = cache.absolute()  # the build below runs in a temporary folder
    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):
        write_source(source_name)
        source = Path(tmp, source_name).read_bytes()
        digest = hashlib.sha256(source + "\0".join([cc, *flags, ca.CasadiMeta.version()])
                                .encode()).hexdigest()[:20]
        library = cache / f"{prefix}-{digest}.so"
        why = verified_library(library)
        if why is None:
            return library
        if why != "its library is missing":
            warnings.warn(f"{what} code generation: the cached {library.name} is not loaded "
                          f"({why}); rebuilding it", CodegenWarning, stacklevel=3)
        try:
            cache.mkdir(mode=0o700, parents=True, exist_ok=True)
            check_cache_dir(cache, "compile cache")
            partial = Path(tmp, library.name)
            subprocess.run([cc, *flags, source_name, "-o", str(partial)], check=True,
                           capture_output=True, timeout=COMPILE_TIMEOUT_S)
            _install(partial, library)
        except (OSError, subprocess.SubprocessError, CacheTrustError) as exc:
            stderr = getattr(exc, "stderr", None) or b""
            why = (stderr.decode(errors="replace").strip().splitlines() or [str(exc)])[-1]
            warnings.warn(f"{what} code generation failed ({why}); using the interpreted "
                          "functions", CodegenWarning, stacklevel=3)
            return None
    if verified_library(library) is not None:  # changed under us: never load it
        warnings.warn(f"{what} code generation: {library.name} changed after it was built; "
                      "using the interpreted functions", CodegenWarning, stacklevel=3)
        return None
    return library
