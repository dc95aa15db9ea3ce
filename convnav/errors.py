"""The one exception tree of convnav.

Every error raised on purpose by the library derives from :class:`ConvnavError`, so a
caller (the CLI, a test, a batch runner) can catch them all in one place. Messages name
the offending field, the value seen and what would be accepted.
"""

from __future__ import annotations


class ConvnavError(Exception):
    """Root of every deliberate convnav error."""


class InvalidParameterError(ConvnavError, ValueError):
    """A parameter is out of range, non-finite, or of the wrong shape."""


class PlanFormatError(ConvnavError, ValueError):
    """A convnav-plan/1 file or object breaks a rule of PLAN_FORMAT.md."""


class HillError(ConvnavError, ValueError):
    """A hill cannot be built, or a query falls where the hill is not defined."""


def require_finite(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise naming ``name`` when it is NaN or infinite."""
    import math

    v = float(value)
    if not math.isfinite(v):
        raise InvalidParameterError(f"`{name}` must be finite, got {value!r}")
    return v


def require_positive(name: str, value: float) -> float:
    """Return ``value`` as a float when it is finite and > 0, else raise naming ``name``."""
    v = require_finite(name, value)
    if v <= 0.0:
        raise InvalidParameterError(f"`{name}` must be > 0, got {value!r}")
    return v
