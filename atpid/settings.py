"""The check every settings dataclass uses: a bad value fails naming its key and its value."""

from __future__ import annotations

import math
import numbers


def require_positive(key: str, value, *, integer: bool = False, allow_zero: bool = False, unit: str = "") -> float:
    """``value`` if it is a finite number > 0 (>= 0 with ``allow_zero``; an int with ``integer``).

    Raises ``ValueError("key=value: must be ...")`` otherwise; bools are not numbers here.
    """
    kinds = numbers.Integral if integer else numbers.Real  # numpy scalars are numbers too
    ok = isinstance(value, kinds) and not isinstance(value, bool) and math.isfinite(value)
    if not (ok and (value >= 0 if allow_zero else value > 0)):
        kind = "an integer" if integer else "a finite number"
        bound = ">= 0" if allow_zero else (">= 1" if integer else "> 0")
        raise ValueError(f"{key}={value!r}: must be {kind} {bound}" + (f" ({unit})" if unit else ""))
    return value
