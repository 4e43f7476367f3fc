"""The check every settings dataclass uses: a bad value fails naming its key and its value."""

from __future__ import annotations

import math
import numbers


def require_positive(key: str, value, *, integer: bool = False, allow_zero: bool = False, unit: str = "") -> float:
    """``value`` if it is a finite number > 0 (>= 0 with ``allow_zero``; an int with ``integer``).

    Raises ``ValueError("key=value: must be ...")`` otherwise; bools are not numbers here.
    """
    kinds = numbers.Integral if integer else numbers.Real  # numpy scalars are numbers too
    ok = isinstance(value, kinds) and is_number(value)
    if not (ok and (value >= 0 if allow_zero else value > 0)):
        kind = "an integer" if integer else "a finite number"
        bound = ">= 0" if allow_zero else (">= 1" if integer else "> 0")
        raise ValueError(f"{key}={value!r}: must be {kind} {bound}" + (f" ({unit})" if unit else ""))
    return value


def is_number(value) -> bool:
    """A finite real number, and not a bool (``True`` is not 1 m); an int too large for a
    float is not finite."""
    if type(value) is float:  # the common case, without the abstract class's check
        return math.isfinite(value)
    if not isinstance(value, numbers.Real) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def require_bool(key: str, value) -> bool:
    """``value`` if it is a bool (not 1, not "yes"); ``ValueError`` naming the key otherwise."""
    if not isinstance(value, bool):
        raise ValueError(f"{key}={value!r}: must be true or false")
    return value


def require_instance(key: str, value, cls: type, *, optional: bool = False):
    """``value`` if it is a ``cls`` (or None with ``optional``); ``TypeError`` naming the
    argument and the value otherwise."""
    if (value is None and optional) or isinstance(value, cls):
        return value
    raise TypeError(f"{key}={value!r}: must be an atpid.{cls.__name__}" + (" or None" if optional else ""))
