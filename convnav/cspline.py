"""Opt-in compiled evaluation of a grid hill's B-spline surface (``UniformSpline.table``).

The numpy evaluation costs ~60 us per call whatever the number of points (it is a dozen
array operations, each with its own overhead), against ~13 us for the paper hill's closed
form; the simulator calls it ~700-3000 times per plan. With a cache directory
(``$CONVNAV_SPLINE_CODEGEN=DIR``) the same arithmetic runs as a small C loop, compiled once
per machine with the system's C compiler and kept as ``DIR/spline-<digest>.so`` under the
compile cache's trust rule (``convnav.ccache``: only a library provably this user's own
build is loaded). It computes exactly what ``UniformSpline.table`` does (same basis
matrices, same clamping of the knot interval, same sums; results agree to rounding,
``tests/test_cspline.py``). Without a compiler, or when the build fails, one CodegenWarning
says so and the numpy evaluation is used.
"""

from __future__ import annotations

import ctypes
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from convnav.ccache import SPLINE_ENV, cache_dir, compiled_library

FloatArray = NDArray[np.float64]
FLAGS = ("-O3", "-fPIC", "-shared")
DEGREES = (3, 5)  # the spline degrees UniformSpline allows, one C function each

SOURCE = r"""
/* T[n][oy][ox] = sum_{ry, rx} By[oy][ry] C[my + ry][mx + rx] Bx[ox][rx], with B = powers . S;
   one function per degree K so that the compiler unrolls the loops over K + 1 terms. */
#define TABLE(NAME, K)                                                                    \
void NAME(const double *coef, long ncx, const double *pts, long n, const double *origin,  \
          const double *step, const double *high, long orders, const double *sx,          \
          const double *sy, double *out)                                                  \
{                                                                                         \
    double bx[4][K + 1], by[4][K + 1], px[K + 1], py[K + 1], row[K + 1];                  \
    long w = orders * (K + 1);                                                            \
    for (long i = 0; i < n; ++i) {                                                        \
        double m[2], t[2];                                                                \
        for (int a = 0; a < 2; ++a) {                                                     \
            double u = (pts[2 * i + a] - origin[a]) / step[a];                            \
            double f = __builtin_floor(u);                                                \
            if (f < 0.0) f = 0.0;                                                         \
            if (f > high[a]) f = high[a];                                                 \
            m[a] = f;                                                                     \
            t[a] = u - f;                                                                 \
        }                                                                                 \
        px[0] = 1.0; py[0] = 1.0;                                                         \
        for (int j = 1; j <= K; ++j) { px[j] = px[j - 1] * t[0]; py[j] = py[j - 1] * t[1]; } \
        for (long o = 0; o < orders; ++o)                                                 \
            for (int r = 0; r <= K; ++r) {                                                \
                double vx = 0.0, vy = 0.0;                                                \
                for (int j = 0; j <= K; ++j) {                                            \
                    vx += px[j] * sx[j * w + o * (K + 1) + r];                            \
                    vy += py[j] * sy[j * w + o * (K + 1) + r];                            \
                }                                                                         \
                bx[o][r] = vx; by[o][r] = vy;                                             \
            }                                                                             \
        const double *patch = coef + (long)m[1] * ncx + (long)m[0];                       \
        double *tab = out + i * orders * orders;                                          \
        for (long oy = 0; oy < orders; ++oy) {                                            \
            for (int rx = 0; rx <= K; ++rx) {                                             \
                double s = 0.0;                                                           \
                for (int ry = 0; ry <= K; ++ry) s += by[oy][ry] * patch[ry * ncx + rx];   \
                row[rx] = s;                                                              \
            }                                                                             \
            for (long ox = 0; ox < orders; ++ox) {                                        \
                double s = 0.0;                                                           \
                for (int rx = 0; rx <= K; ++rx) s += row[rx] * bx[ox][rx];                \
                tab[oy * orders + ox] = s;                                                \
            }                                                                             \
        }                                                                                 \
    }                                                                                     \
}
TABLE(spline_table_3, 3)
TABLE(spline_table_5, 5)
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
    return lib



def compiled_table_function(degree: int, explicit: str | Path | None = None) -> Any:
    """The C table function for splines of ``degree`` when a cache directory is named
    (``explicit``, else $CONVNAV_SPLINE_CODEGEN) and the library builds; None otherwise
    (the numpy path)."""
    directory = cache_dir(explicit, SPLINE_ENV)
    if directory is None:
        return None
    lib = _load(directory)
    return None if lib is None else getattr(lib, f"spline_table_{degree}")
