"""JSON encoding shared by every type that saves itself (core: imports only the errors and
:mod:`tourplan.checks`).

Every saved object is a JSON object with a ``"format"`` (``"tourplan.instance"``,
``"tourplan.plan"``, ``"tourplan.cover"``...) and a ``"version"``; floats are
written with Python's shortest round-trip representation, so a load after a
save is exact.
"""

from __future__ import annotations

import enum
import math
from typing import Any

import numpy as np

from .checks import is_number, non_number
from .errors import FormatError

__all__ = ["to_jsonable", "check_header", "number", "decode_array", "FORMAT_VERSION"]

FORMAT_VERSION = 1


def to_jsonable(obj: Any) -> Any:
    """Convert numpy arrays, scalars, enums, tuples and ``to_dict`` objects into JSON values."""
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, enum.Enum):
        return obj.value
    if hasattr(obj, "to_dict"):
        return to_jsonable(obj.to_dict())
    return obj


def check_header(data: Any, fmt: str, where: str, versions=(FORMAT_VERSION,),
                 default_format: bool = False) -> None:
    """Raise FormatError unless ``data`` is an object of format ``fmt`` in a known version."""
    if not isinstance(data, dict):
        raise FormatError(f"{where}: expected a JSON object, got {type(data).__name__}")
    got = data.get("format", fmt if default_format else None)
    if got != fmt:
        raise FormatError(f"{where}: 'format' is {got!r}, expected {fmt!r}")
    version = data.get("version", versions[-1] if default_format else None)
    if isinstance(version, bool) or version not in versions:
        raise FormatError(f"{where}: unsupported version {version!r} of {fmt!r} "
                          f"(this tourplan reads version {', '.join(map(str, versions))})")


def number(value: Any, where: str, *, allow_none: bool = False) -> float | None:
    """A finite JSON number (not a boolean or a string), else FormatError naming ``where``."""
    if value is None and allow_none:
        return None
    if not is_number(value):
        raise FormatError(f"{where} must be a number, got {value!r:.60}")
    try:
        x = float(value)
    except OverflowError:
        raise FormatError(f"{where} is too large: {str(value)[:40]}...") from None
    if not math.isfinite(x):
        raise FormatError(f"{where} must be finite, got {value!r}")
    return value if isinstance(value, int) else x


def decode_array(value: Any, *, integer: bool = False) -> np.ndarray:
    """A JSON array of finite numbers (integers only with ``integer``) as a numpy array.

    Raises ValueError saying what is wrong (the caller names the field and the file).
    """
    if isinstance(value, (str, bool, dict)) or not isinstance(value, list):
        raise ValueError(f"must be an array, got {type(value).__name__}")
    arr = np.array(value)
    if arr.size and arr.dtype.kind not in ("iu" if integer else "iuf"):
        raise ValueError("must hold integers" if integer and arr.dtype.kind == "f"
                         else f"must hold numbers only, got {arr.dtype}")
    if arr.size and arr.dtype.kind == "f" and not np.isfinite(arr).all():
        raise ValueError("must hold finite numbers")
    bad = non_number(value) if arr.size else None
    if bad is not None:
        # numpy reads [0, true, 2] as [0, 1, 2]: a boolean among numbers is a corruption
        raise ValueError(f"must hold numbers only, got {bad}")
    return arr
