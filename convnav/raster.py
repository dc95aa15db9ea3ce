"""Reading a DEM's raster: ``.npy``, ``.npz`` and GeoTIFF files, checked before they are read
(a regular file, at most MAX_DEM_FILE_BYTES, at most MAX_DEM_CELLS cells: a ``.npy`` header
is read alone first), and the cells without data refused with where they are
(``check_voids``). ``convnav.dem`` turns the raster into a hill."""

from __future__ import annotations

import stat
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from convnav.errors import HillError

MAX_DEM_CELLS = 25_000_000  # a file's raster is refused beyond this, before it is read
MAX_DEM_FILE_BYTES = 2 * 2**30
SUFFIXES = (".npy", ".npz", ".tif", ".tiff")
# values that mark a void in common DEM products (SRTM's int16 voids, ArcGIS/ASCII grids,
# GDAL's float32 default), refused unless ``nodata`` says otherwise
NODATA_MARKERS = (-32768.0, -32767.0, -9999.0, float(np.finfo(np.float32).min))


def regular_file(p: Path, what: str) -> None:
    """Refuse a path that is missing, not a regular file (a FIFO or device is never
    opened) or larger than MAX_DEM_FILE_BYTES, naming ``what`` and the path."""
    try:
        st = p.stat()
    except FileNotFoundError:
        raise HillError(f"{what} not found: {p}") from None
    except OSError as exc:
        raise HillError(f"{what} {p}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise HillError(f"{what} {p} is not a regular file")
    if st.st_size > MAX_DEM_FILE_BYTES:
        raise HillError(f"{what} {p} is {st.st_size} bytes, more than the "
                        f"{MAX_DEM_FILE_BYTES} a DEM file may have")


def check_raster_shape(shape: tuple[int, ...], where: str) -> None:
    """Refuse a raster that is not 2-D or holds more than MAX_DEM_CELLS cells."""
    if len(shape) != 2:
        raise HillError(f"{where}: a DEM must be a 2-D raster, got shape {shape}")
    if shape[0] * shape[1] > MAX_DEM_CELLS:
        raise HillError(f"{where}: {shape[0]} x {shape[1]} cells, more than the "
                        f"{MAX_DEM_CELLS} convnav reads; crop the file first")


def read_npy_stream(fh: Any, where: str) -> NDArray[Any]:
    """An array from an open .npy stream, its header checked (2-D, bounded, numeric)
    before any data is read."""
    from numpy.lib import format as npformat

    try:
        version = npformat.read_magic(fh)
        header = (npformat.read_array_header_1_0 if version == (1, 0)
                  else npformat.read_array_header_2_0)(fh)
    except (ValueError, OSError, EOFError) as exc:
        raise HillError(f"{where} is not a readable .npy array ({exc})") from None
    shape, fortran, dtype = header
    check_raster_shape(tuple(shape), where)
    if dtype.kind not in "iuf" or dtype.hasobject:
        raise HillError(f"{where}: heights must be real numbers, got dtype {dtype}")
    count = int(shape[0]) * int(shape[1])
    data = fh.read(count * dtype.itemsize)
    if len(data) != count * dtype.itemsize:
        raise HillError(f"{where} is truncated ({len(data)} of {count * dtype.itemsize} "
                        "bytes of data)")
    arr = np.frombuffer(data, dtype=dtype)
    return arr.reshape(shape[::-1]).T if fortran else arr.reshape(shape)


def _read_npz(p: Path, name: str | None) -> NDArray[Any]:
    try:
        with zipfile.ZipFile(p) as zf:
            members = [m[:-4] for m in zf.namelist() if m.endswith(".npy")]
            if name is None:
                if "elevation" in members:
                    name = "elevation"
                elif len(members) == 1:
                    name = members[0]
                else:
                    raise HillError(f"DEM file {p} holds arrays {members}; name one in "
                                    "`hill.array`")
            if name not in members:
                raise HillError(f"`hill.array` {name!r} is not in {p} (it holds {members})")
            with zf.open(name + ".npy") as fh:
                return read_npy_stream(fh, f"DEM file {p}[{name}]")
    except (zipfile.BadZipFile, OSError) as exc:
        raise HillError(f"DEM file {p} is not a readable .npz archive ({exc})") from None


def _read_tiff(p: Path) -> tuple[NDArray[Any], float | None]:
    """A GeoTIFF's first page and its GDAL_NODATA value (None without the tag)."""
    try:
        import tifffile
    except ImportError:
        raise HillError("reading GeoTIFF needs tifffile: pip install 'convnav[dem]'") \
            from None
    try:
        with tifffile.TiffFile(p) as tf:
            page = tf.pages[0]
            check_raster_shape(tuple(page.shape), f"DEM file {p}")
            arr = page.asarray()
            tag = getattr(page, "tags", {}).get("GDAL_NODATA")
            raw = None if tag is None else tag.value
    except HillError:
        raise
    except Exception as exc:  # tifffile raises many kinds for a damaged file
        raise HillError(f"DEM file {p} is not a readable GeoTIFF ({exc})") from None
    if arr.dtype.kind not in "iuf":
        raise HillError(f"DEM file {p}: heights must be real numbers, got dtype {arr.dtype}")
    nodata = None
    if raw is not None:
        try:
            nodata = float(str(raw).strip().strip("\x00"))
        except ValueError:
            raise HillError(f"DEM file {p}: its GDAL_NODATA tag {str(raw)[:40]!r} is not a "
                            "number; give `hill.nodata`") from None
    return np.asarray(arr), nodata


def read_raster(p: Path, array: str | None) -> tuple[NDArray[Any], float | None]:
    """The raster of a DEM file, as stored (rows as in the file), and the no-data value
    the file declares (a GeoTIFF's GDAL_NODATA tag; None for the others)."""
    suffix = p.suffix.lower()
    if suffix not in SUFFIXES:
        raise HillError(f"DEM file {p}: the name must end in one of {list(SUFFIXES)}")
    if array is not None and suffix != ".npz":
        raise HillError("`hill.array` applies to a .npz file only")
    regular_file(p, "DEM file")
    if suffix == ".npy":
        with open(p, "rb") as fh:
            return read_npy_stream(fh, f"DEM file {p}"), None
    if suffix == ".npz":
        return _read_npz(p, array), None
    return _read_tiff(p)


def check_voids(z: NDArray[Any], nodata: float | None, declared: bool, where: str,
                offset: tuple[int, int] = (0, 0)) -> None:
    """Refuse a raster with cells without data: not finite, equal to ``nodata``, or, when no
    no-data value is ``declared``, equal to one of NODATA_MARKERS. The message names how
    many and the file's rows and columns (``offset``: the crop's first row and column)
    that hold them. A value is compared in the raster's own type: a float32 raster's
    lowest value matches its tag written to 15 digits (-3.40282346638529e+38)."""
    a = np.asarray(z)

    def equal(value: float) -> NDArray[np.bool_]:
        if a.dtype.kind != "f":
            return np.asarray(a == value)
        with np.errstate(over="ignore"):  # a value beyond the type's range matches none
            cast = a.dtype.type(value)
        return np.asarray((a == cast) & np.isfinite(cast))

    void = ~np.isfinite(a) if a.dtype.kind == "f" else np.zeros(a.shape, dtype=bool)
    marker = None
    if nodata is not None:
        void |= equal(nodata)
    elif not declared:
        for m in NODATA_MARKERS:
            found = equal(m)
            if np.any(found):
                marker = m
                void |= found
    if not np.any(void):
        return
    rows, cols = np.nonzero(void)
    box = (f"rows {offset[0] + rows.min()}-{offset[0] + rows.max()}, columns "
           f"{offset[1] + cols.min()}-{offset[1] + cols.max()} as stored")
    n = int(void.sum())
    one = n == 1
    what = (f"{'holds' if one else 'hold'} {marker:g}, a usual no-data marker (set "
            "`hill.nodata` to it, or to null if it is a real height)" if marker is not None
            else f"{'has' if one else 'have'} no data")
    raise HillError(f"{where}: {n} cell{'' if one else 's'} {what}, within {box}; choose a "
                    "`hill.crop` without them")
