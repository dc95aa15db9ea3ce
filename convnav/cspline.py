"""Compiled evaluation of a grid hill's B-spline surface (``UniformSpline.table``) and of
the simulator's right-hand side on it.

The numpy evaluation costs ~60 us per call whatever the number of points (it is a dozen
array operations, each with its own overhead), against ~13 us for the paper hill's closed
form; the simulator calls it ~700-3000 times per plan. The same arithmetic runs as a small
C loop, compiled once per machine with the system's C compiler and kept as
``DIR/spline-<digest>.so`` under the compile cache's trust rule (``convnav.ccache``: only a
library provably this user's own build is loaded). DIR is $CONVNAV_SPLINE_CODEGEN when it
is set (a folder; "off" or "" for numpy only), else ``$XDG_CACHE_HOME/convnav`` or
``~/.cache/convnav``. The table computes exactly what ``UniformSpline.table`` does (same
basis matrices, same clamping of the knot interval, same sums), and the right-hand side
``convnav.simulate._segment_rhs``'s formulas; results agree to rounding
(``tests/test_cspline.py``). Without a compiler the numpy evaluation is used: quietly for
the default folder, with one CodegenWarning for a folder that was named.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import warnings
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from convnav.ccache import (
    SPLINE_ENV,
    CacheTrustError,
    CodegenWarning,
    cache_dir,
    check_cache_dir,
    compiled_library,
    compiler_name,
    default_cache_dir,
)

FloatArray = NDArray[np.float64]
FLAGS = ("-O3", "-fPIC", "-shared")
DEGREES = (3, 5)  # the spline degrees UniformSpline allows, one C function each

SOURCE = r"""
/* T[oy][ox] = sum_{ry, rx} By[oy][ry] C[my + ry][mx + rx] Bx[ox][rx], with B = powers . S,
   at one point; one function per degree K so that the compiler unrolls the loops over K + 1
   terms. S (sx, sy) is laid out [j][o][r] with row width w; orders <= w / (K + 1). */
#define POINT(NAME, K)                                                                    \
static void NAME(const double *coef, long ncx, const double *pt, const double *origin,    \
                 const double *step, const double *high, long orders, long w,             \
                 const double *sx, const double *sy, double *tab)                         \
{                                                                                         \
    double bx[4][K + 1], by[4][K + 1], px[K + 1], py[K + 1], row[K + 1], m[2], t[2];      \
    for (int a = 0; a < 2; ++a) {                                                         \
        double u = (pt[a] - origin[a]) / step[a];                                         \
        double f = __builtin_floor(u);                                                    \
        if (f < 0.0) f = 0.0;                                                             \
        if (f > high[a]) f = high[a];                                                     \
        m[a] = f;                                                                         \
        t[a] = u - f;                                                                     \
    }                                                                                     \
    px[0] = 1.0; py[0] = 1.0;                                                             \
    for (int j = 1; j <= K; ++j) { px[j] = px[j - 1] * t[0]; py[j] = py[j - 1] * t[1]; }  \
    for (long o = 0; o < orders; ++o)                                                     \
        for (int r = 0; r <= K; ++r) {                                                    \
            double vx = 0.0, vy = 0.0;                                                    \
            for (int j = 0; j <= K; ++j) {                                                \
                vx += px[j] * sx[j * w + o * (K + 1) + r];                                \
                vy += py[j] * sy[j * w + o * (K + 1) + r];                                \
            }                                                                             \
            bx[o][r] = vx; by[o][r] = vy;                                                 \
        }                                                                                 \
    const double *patch = coef + (long)m[1] * ncx + (long)m[0];                           \
    for (long oy = 0; oy < orders; ++oy) {                                                \
        for (int rx = 0; rx <= K; ++rx) {                                                 \
            double s = 0.0;                                                               \
            for (int ry = 0; ry <= K; ++ry) s += by[oy][ry] * patch[ry * ncx + rx];       \
            row[rx] = s;                                                                  \
        }                                                                                 \
        for (long ox = 0; ox < orders; ++ox) {                                            \
            double s = 0.0;                                                               \
            for (int rx = 0; rx <= K; ++rx) s += row[rx] * bx[ox][rx];                    \
            tab[oy * orders + ox] = s;                                                    \
        }                                                                                 \
    }                                                                                     \
}

#define TABLE(NAME, POINT_FN, K)                                                          \
void NAME(const double *coef, long ncx, const double *pts, long n, const double *origin,  \
          const double *step, const double *high, long orders, const double *sx,          \
          const double *sy, double *out)                                                  \
{                                                                                         \
    for (long i = 0; i < n; ++i)                                                          \
        POINT_FN(coef, ncx, pts + 2 * i, origin, step, high, orders, orders * (K + 1),    \
                 sx, sy, out + i * orders * orders);                                      \
}

/* The simulator's right-hand side for one plan segment (convnav.simulate._segment_rhs, the
   same formulas in the same order): z = (nominal, particles) positions, then Phi (2 x 2)
   row by row; live[i] = 0 for a robot that stands still; ctl = (cos theta, sin theta, p,
   alpha, x_min, x_max, y_min, y_max) with the box the robots may reach; sx, sy hold three
   orders (w = 3 (K + 1)). Writes dz/dt (2 nrob + 6) and, over the live robots (+inf when
   none is), the least |grad h|^2 and the least distance to the box's edge (< 0 outside),
   for the flat-ground and off-map events (convnav.stops). Returns 1 when every entry of
   dz/dt is finite, else 0. */
#define RHS(NAME, POINT_FN, K)                                                            \
int NAME(const double *coef, long ncx, const double *origin, const double *step,          \
         const double *high, const double *sx, const double *sy, const double *z,         \
         long nrob, const double *live, const double *ctl, double *out, double *least)    \
{                                                                                         \
    double c = ctl[0], s = ctl[1], p = ctl[2], alpha = ctl[3], tab[9], sc0 = 0.0;         \
    double h00 = 0.0, h01 = 0.0, h11 = 0.0, g0x = 0.0, g0y = 0.0, g2 = 1.0 / 0.0, gap = g2; \
    long w = 3 * (K + 1), npos = 2 * nrob;                                                \
    for (long i = 0; i < nrob; ++i) {                                                     \
        long orders = i == 0 ? 3 : 2;                                                     \
        POINT_FN(coef, ncx, z + 2 * i, origin, step, high, orders, w, sx, sy, tab);       \
        double gx = tab[1], gy = tab[orders], nn = gx * gx + gy * gy, sc = 0.0;           \
        if (i == 0) { h00 = tab[2]; h01 = tab[4]; h11 = tab[6]; g0x = gx; g0y = gy; }     \
        if (live[i] != 0.0) {                                                             \
            const double *q = z + 2 * i;                                                  \
            double e = q[0] - ctl[4], e1 = ctl[5] - q[0], e2 = q[1] - ctl[6];             \
            double e3 = ctl[7] - q[1];                                                    \
            sc = alpha * __builtin_pow(nn, -0.5 * p);                                     \
            if (g2 == g2 && !(nn >= g2)) g2 = nn; /* a NaN stays */                         \
            if (!(e1 >= e)) e = e1;                                                       \
            if (!(e2 >= e)) e = e2;                                                       \
            if (!(e3 >= e)) e = e3;                                                       \
            if (gap == gap && !(e >= gap)) gap = e;                                       \
        }                                                                                 \
        if (i == 0) sc0 = sc;                                                             \
        double vx = sc * gx, vy = sc * gy;                                                \
        out[2 * i] = c * vx - s * vy;                                                     \
        out[2 * i + 1] = s * vx + c * vy;                                                 \
    }                                                                                     \
    least[0] = g2; least[1] = gap;                                                        \
    double k = p / (g0x * g0x + g0y * g0y);                                               \
    double p00 = 1.0 - k * g0x * g0x, p01 = -k * g0x * g0y, p11 = 1.0 - k * g0y * g0y;    \
    double a00 = p00 * h00 + p01 * h01, a01 = p00 * h01 + p01 * h11;                      \
    double a10 = p01 * h00 + p11 * h01, a11 = p01 * h01 + p11 * h11;                      \
    double j00 = c * (sc0 * a00) - s * (sc0 * a10), j10 = s * (sc0 * a00) + c * (sc0 * a10); \
    double j01 = c * (sc0 * a01) - s * (sc0 * a11), j11 = s * (sc0 * a01) + c * (sc0 * a11); \
    const double *f = z + npos;                                                           \
    out[npos] = j00 * f[0] + j01 * f[2];                                                  \
    out[npos + 1] = j00 * f[1] + j01 * f[3];                                              \
    out[npos + 2] = j10 * f[0] + j11 * f[2];                                              \
    out[npos + 3] = j10 * f[1] + j11 * f[3];                                              \
    out[npos + 4] = __builtin_hypot(out[0], out[1]);                                      \
    out[npos + 5] = j00 + j11;                                                            \
    double sum = 0.0;                                                                     \
    for (long i = 0; i < npos + 6; ++i) sum += out[i] - out[i]; /* NaN unless finite */   \
    return sum == 0.0;                                                                    \
}

POINT(point_3, 3)
POINT(point_5, 5)
TABLE(spline_table_3, point_3, 3)
TABLE(spline_table_5, point_5, 5)
RHS(spline_rhs_3, point_3, 3)
RHS(spline_rhs_5, point_5, 5)
"""


def _write_source(name: str) -> None:
    Path(name).write_text(SOURCE, encoding="ascii")


@cache
def _load(directory: Path) -> ctypes.CDLL | None:
    """The compiled evaluator from ``directory`` (built there if missing), or None."""
    library = compiled_library(_write_source, "spline.c", "spline", directory, FLAGS,
                               "spline")
    if library is None:
        return None
    lib = ctypes.CDLL(str(library))
    p, n = ctypes.c_void_p, ctypes.c_long
    for k in DEGREES:
        f = getattr(lib, f"spline_table_{k}")
        f.restype = None
        f.argtypes = [p, n, p, n, p, p, p, n, p, p, p]
        f = getattr(lib, f"spline_rhs_{k}")
        f.restype = ctypes.c_int
        f.argtypes = [p, n, p, p, p, p, p, p, n, p, p, p, p]
    return lib



def _default_directory() -> Path | None:
    """The default cache (``convnav.ccache.default_cache_dir``) when compiled code may be
    built and loaded there; None, for the numpy path, where there is no C compiler or the
    folder cannot be made (quietly: the numpy path is the same surface), or where it exists
    and is not this user's own (with one CodegenWarning: compiled code is never loaded from
    a folder someone else could write)."""
    directory = default_cache_dir()
    if directory is None or shutil.which(compiler_name()) is None:
        return None
    try:
        check_cache_dir(directory, "the default spline cache")
        directory.mkdir(mode=0o700, parents=True, exist_ok=True)
        return check_cache_dir(directory, "the default spline cache")
    except CacheTrustError as exc:
        warnings.warn(f"spline code generation: {exc}; using numpy (set {SPLINE_ENV} to a "
                      "folder of your own, or to off)", CodegenWarning, stacklevel=4)
    except OSError:
        pass
    return None


def compiled_functions(degree: int, explicit: str | Path | None = None
                       ) -> tuple[Any, Any] | None:
    """The C (table, segment right-hand side) functions for splines of ``degree``, or None
    (the numpy path). The cache is ``explicit``, else $CONVNAV_SPLINE_CODEGEN (a folder,
    or "off"), else the default one (``_default_directory``)."""
    if explicit is None and os.environ.get(SPLINE_ENV) is None:
        directory = _default_directory()
    else:
        directory = cache_dir(explicit, SPLINE_ENV)
    if directory is None:
        return None
    lib = _load(directory)
    if lib is None:
        return None
    return getattr(lib, f"spline_table_{degree}"), getattr(lib, f"spline_rhs_{degree}")


class SegmentRhs:
    """The simulator's right-hand side for one plan segment in C (``spline_rhs_K`` above, with
    robots ``live`` (n + 1,) and ``ctl`` = (cos theta, sin theta, p, alpha, and the reach box
    x_min, x_max, y_min, y_max):
    ``convnav.simulate._segment_rhs``'s formulas, at about a third of its cost on a grid
    hill). Its buffers and their addresses are its own, so one instance serves one
    integration (one thread); each call returns a fresh array."""

    def __init__(self, fn: Any, constants: tuple[Any, ...], live: NDArray[np.bool_],
                 ctl: tuple[float, ...]) -> None:
        nrob = int(live.size)
        self._fn, self._constants = fn, constants
        self._z = np.empty(2 * nrob + 6)
        self._live = live.astype(float)
        self._ctl = np.array(ctl, dtype=float)
        self._out, self._least = np.empty(2 * nrob + 6), np.empty(2)
        at = [ctypes.c_void_p(a.ctypes.data) for a in
              (self._z, self._live, self._ctl, self._out, self._least)]
        self._args = (*constants, at[0], ctypes.c_long(nrob), *at[1:])

    def __call__(self, z: FloatArray) -> tuple[FloatArray, float, float, bool]:
        """(dz/dt, the least |grad h|^2 and the least distance to the box's edge over the
        live robots, whether every entry of dz/dt is finite) at the state z."""
        self._z[...] = z
        finite = self._fn(*self._args)
        g2, gap = self._least.tolist()
        return self._out.copy(), g2, gap, finite == 1
