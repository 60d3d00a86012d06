"""Named errors of pinwalk and the one validation helper every module uses.

Every check on user-facing numbers goes through :func:`check_range` /
:func:`check_finite`, so a bad value always produces the same kind of message:
the parameter's name, its value and the allowed range.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = [
    "check_choice",
    "ParameterError",
    "CycleInfeasibleError",
    "ModelError",
    "CliError",
    "SignalError",
    "check_finite",
    "check_int",
    "check_range",
]


class ParameterError(ValueError):
    """A parameter is non-finite or outside its physically meaningful range."""


class CycleInfeasibleError(ParameterError):
    """A requested motion cycle cannot exist under the walker's limits (2-25)..(2-27)."""


class ModelError(ValueError):
    """A robot description (URDF, frames, limits) is missing or malformed."""


class CliError(Exception):
    """A user error found by the command line itself (e.g. an unusable output directory)."""


class SignalError(LookupError):
    """A signal asked of a walk that it did not record (e.g. torques of a point mass)."""


def _fmt(x: Any) -> str:
    if isinstance(x, float):
        return f"{x:.6g}"
    return repr(x)


def check_finite(name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise :class:`ParameterError` if NaN/inf/not a number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} is not a number; allowed: a finite real "
                             "number") from None
    if not math.isfinite(v):
        raise ParameterError(f"{name} = {_fmt(v)} is not finite; allowed: a finite real number")
    return v


def check_range(
    name: str,
    value: Any,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> float:
    """Validate that ``lo <= value <= hi`` (or strict, per side) and return it as a float.

    Raises :class:`ParameterError` naming the parameter, the value and the allowed range.
    """
    v = check_finite(name, value)
    bad_lo = v <= lo if lo_open else v < lo
    bad_hi = v >= hi if hi_open else v > hi
    if bad_lo or bad_hi:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        u = f" {unit}" if unit else ""
        raise ParameterError(
            f"{name} = {_fmt(v)}{u} is outside the allowed range "
            f"{left}{_fmt(lo)}, {_fmt(hi)}{right}{u}"
        )
    return v


def check_choice(kind: str, value: Any, choices, error: type[Exception] = ParameterError) -> Any:
    """Return ``value`` if it is one of ``choices``, else raise ``error`` listing them.

    The one message every registry lookup gives: ``plant = 'x' is not a known plant;
    available: swm, cwm, torso, robot``.
    """
    if value not in choices:
        raise error(f"{kind} = {value!r} is not a known {kind}; available: "
                    f"{', '.join(map(str, choices))}")
    return value


def check_int(name: str, value: Any, lo: float = -math.inf, hi: float = math.inf) -> int:
    """Validate that ``value`` is a whole number with ``lo <= value <= hi`` and return it.

    Raises :class:`ParameterError` naming the parameter, the value and the allowed range.
    """
    v = check_range(name, value, lo, hi)
    if isinstance(value, bool) or v != int(v):
        raise ParameterError(f"{name} = {_fmt(value)} is not a whole number; allowed: a whole "
                             f"number in [{_fmt(lo)}, {_fmt(hi)}]")
    return int(v)
