"""The one place for each check that several modules need.

Each rule is written once here and imported where it is used: the time limit
of a call (:func:`check_time_limit`), and (see below) closed orders, coverage
and numbers.
"""

from __future__ import annotations

import numpy as np

__all__ = ["check_time_limit", "MAX_TIME_LIMIT"]

MAX_TIME_LIMIT = 1e9  # seconds (~32 years): larger values are a unit mistake


def check_time_limit(value, name: str = "time_limit") -> float | None:
    """The one check of a solver's time limit: None (no limit) or a finite number of seconds > 0.

    Raises
    ------
    ValueError
        Naming ``name`` and the value: a boolean, a string, NaN, an infinity,
        ``<= 0`` or more than :data:`MAX_TIME_LIMIT` seconds.
    """
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or isinstance(value, (str, bytes)):
        raise ValueError(f"{name} must be a number of seconds or None, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be a number of seconds or None, "
                         f"got {_short(value)}") from None
    if not (np.isfinite(x) and 0 < x <= MAX_TIME_LIMIT):
        raise ValueError(f"{name} must be finite and > 0 (at most {MAX_TIME_LIMIT:g} s), "
                         f"got {value!r}")
    return x


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
