"""Safe file output: paths checked before any work, files written atomically.

``check_output_file`` refuses, with one line naming the option, an output path that is
empty, ends in a separator, is a folder, a symbolic link, a FIFO, a device or a socket,
lies under a file, or sits where no file can be created. ``atomic_write_text`` writes a
temporary file beside the target, flushes it to disk and renames it into place, so a
crash leaves the old file or the new one, never half; an existing file keeps its mode, a
new one gets the mode the umask gives. Symbolic links are refused rather than followed or
replaced: the user's link is never turned into a regular file.
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path
from typing import Any

from convnav.errors import ConvnavError


class OutputError(ConvnavError):
    """An output path that cannot, or must not, be written."""


def _nearest_existing(p: Path) -> Path:
    a = p
    while not os.path.lexists(a):
        if a.parent == a:
            break
        a = a.parent
    return a


def _check_folder(folder: Path, name: str, target: Path, probe: bool = True) -> None:
    """``folder`` (or the nearest of its ancestors that exists) must be a writable folder;
    with ``probe``, one where a file can really be created."""
    base = _nearest_existing(folder)
    if base.is_symlink() and base != folder:
        base = base.resolve()
    if not base.is_dir():
        raise OutputError(f"`{name}` {target}: {base} is not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise OutputError(f"`{name}` {target}: cannot create files in {base}")
    if not probe:
        return
    try:  # some folders (/proc, read-only mounts) refuse new files whatever access() says
        fd, probe_file = tempfile.mkstemp(prefix=".convnav-probe.", dir=base)
    except OSError as exc:
        raise OutputError(f"`{name}` {target}: cannot create files in {base} "
                          f"({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe_file)


def check_output_file(path: str | Path, name: str = "--out", *, probe: bool = True) -> Path:
    """The output file path, checked (see the module docstring); OutputError otherwise.
    ``probe`` creates and removes a file in its folder, for checks made before any work;
    ``atomic_write_text`` skips it, since its own temporary file is the same test."""
    text = os.fspath(path)
    if not text:
        raise OutputError(f"`{name}` is empty; give a file name")
    if text.endswith((os.sep, "/")):
        raise OutputError(f"`{name}` {text} ends in a separator; give a file name")
    p = Path(text)
    if p.is_symlink():
        raise OutputError(f"`{name}` {p} is a symbolic link; give the path of the file itself")
    if os.path.lexists(p):
        mode = os.lstat(p).st_mode
        if stat.S_ISDIR(mode):
            raise OutputError(f"`{name}` {p} is a folder; give a file name")
        if not stat.S_ISREG(mode):
            raise OutputError(f"`{name}` {p} is not a regular file (a FIFO, device or "
                              "socket); it is not replaced")
        if not os.access(p, os.W_OK):
            raise OutputError(f"`{name}` {p} is not writable")
    _check_folder(p.parent, name, p, probe)
    return p


def check_output_folder(path: str | Path, name: str = "--out") -> Path:
    """An output folder path: absent (it will be created) or a folder, never a file or
    link to one; OutputError otherwise."""
    text = os.fspath(path)
    if not text:
        raise OutputError(f"`{name}` is empty; give a folder")
    p = Path(text)
    if os.path.lexists(p):
        if not p.is_dir():
            raise OutputError(f"`{name}` {p} is not a folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise OutputError(f"`{name}` {p} is not writable")
        return p
    _check_folder(p.parent, name, p)
    return p


def _new_file_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 text atomically (see the module docstring); OutputError on failure."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write bytes atomically (see the module docstring; figures and recordings go through
    it too); OutputError on failure."""
    p = check_output_file(path, "output", probe=False)
    mode = stat.S_IMODE(os.stat(p).st_mode) if p.exists() else _new_file_mode()
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)
    except OSError as exc:
        raise OutputError(f"cannot write {p}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fchmod(fh.fileno(), mode)
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OutputError(f"cannot write {p}: {exc.strerror or exc}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's content (hex), read in 1 MiB blocks."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save_figure(fig: Any, path: str | Path, dpi: int = 130) -> Path:
    """A matplotlib figure as PNG through ``atomic_write_bytes``: never through a symbolic
    link, never half a file."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return atomic_write_bytes(path, buf.getvalue())
