"""The one exception tree of convnav.

Every error raised on purpose by the library derives from :class:`ConvnavError`, so a
caller (the CLI, a test, a batch runner) can catch them all in one place. Messages name
the offending field, the value seen and what would be accepted.
"""

from __future__ import annotations

import math
from enum import Enum
from typing import TypeVar

E = TypeVar("E", bound=Enum)


class ConvnavError(Exception):
    """Root of every deliberate convnav error."""


class InvalidParameterError(ConvnavError, ValueError):
    """A parameter is out of range, non-finite, or of the wrong shape."""


class PlanFormatError(ConvnavError, ValueError):
    """A convnav-plan/1 file or object breaks a rule of PLAN_FORMAT.md."""


class SimulationError(ConvnavError):
    """The integration could not continue (e.g. a robot reached a point where grad h = 0)."""


class HillError(ConvnavError, ValueError):
    """A hill cannot be built, or a query falls where the hill is not defined."""


def check_number(name: str, value: object, *, low: float | None = None,
                 strict: bool = False) -> float:
    """``value`` as a float, or InvalidParameterError naming ``name`` when it is not a finite
    real number, or is below ``low`` (or equal to it, with ``strict``)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or \
            not math.isfinite(value):
        raise InvalidParameterError(f"`{name}` must be a finite number, got {value!r}")
    if low is not None and (value < low or (strict and value == low)):
        raise InvalidParameterError(
            f"`{name}` must be {'>' if strict else '>='} {low:g}, got {value!r}")
    return float(value)


def check_integer(name: str, value: object, *, low: int, high: int | None = None) -> int:
    """``value`` as an int, or InvalidParameterError naming ``name`` when it is not an
    integer >= ``low`` (and <= ``high``, when given)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise InvalidParameterError(f"`{name}` must be an integer >= {low}, got {value!r}")
    if high is not None and value > high:
        raise InvalidParameterError(f"`{name}` must be <= {high}, got {value!r}")
    return value


def check_choice(name: str, value: object, enum: type[E]) -> E:
    """``value`` as a member of ``enum``, or InvalidParameterError naming ``name`` and
    listing the allowed values."""
    try:
        return enum(value)
    except ValueError:
        raise InvalidParameterError(
            f"`{name}` must be one of {[m.value for m in enum]}, got {value!r}") from None


def json_number(v: float | None) -> float | None:
    """A number for JSON output: the float itself if finite, else None (JSON has no NaN)."""
    return float(v) if v is not None and math.isfinite(v) else None
