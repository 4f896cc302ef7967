"""JSON encoding shared by every type that saves itself (core: imports only the errors and
:mod:`tourplan.checks`).

Every saved object is a JSON object with a ``"format"`` (``"tourplan.instance"``,
``"tourplan.plan"``, ``"tourplan.cover"``...) and a ``"version"``; floats are
written with Python's shortest round-trip representation, so a load after a
save is exact.
"""

from __future__ import annotations

import contextvars
import enum
import json
import math
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np

from .checks import is_number, non_number
from .errors import FormatError

__all__ = ["to_jsonable", "check_header", "number", "decode_array", "FORMAT_VERSION",
           "ArraySink", "ARRAY_KEY", "SIDECAR_MIN_SIZE", "pack_route", "non_number_in",
           "json_chunks"]

FORMAT_VERSION = 1

ARRAY_KEY = "$array"
"""In a file with binary arrays, ``{"$array": "a3"}`` stands for the array ``a3`` of its
``.npz`` (:mod:`tourplan.io` resolves it before ``from_dict`` reads the value)."""

SIDECAR_MIN_SIZE = 64
"""Arrays of at least this many numbers go to the binary part of a file written with an
:class:`ArraySink` (smaller ones stay JSON lists in the header)."""

_SINK: contextvars.ContextVar[ArraySink | None] = contextvars.ContextVar("tourplan_array_sink",
                                                                         default=None)


class ArraySink:
    """While active (``with ArraySink() as sink:``), :func:`to_jsonable` stores every numeric
    array of at least :data:`SIDECAR_MIN_SIZE` numbers in ``sink.arrays`` and writes
    ``{"$array": key}`` in its place, so ``to_dict`` builds no Python list of it.

    Attributes
    ----------
    arrays
        ``key -> ndarray``, in the order met.
    size
        Numbers stored (the sum of the arrays' sizes).
    """

    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}
        self.size = 0
        self._token: contextvars.Token | None = None

    def add(self, arr: np.ndarray) -> dict:
        """Store ``arr`` and return the reference that replaces it."""
        key = f"a{len(self.arrays)}"
        self.arrays[key] = np.ascontiguousarray(arr)
        self.size += int(arr.size)
        return {ARRAY_KEY: key}

    def __enter__(self) -> ArraySink:
        self._token = _SINK.set(self)
        return self

    def __exit__(self, *exc) -> None:
        _SINK.reset(self._token)


def _sunk(arr: np.ndarray):
    """The reference replacing ``arr`` when a sink takes it, else None."""
    sink = _SINK.get()
    if sink is None or arr.dtype.kind not in "biuf" or arr.size < SIDECAR_MIN_SIZE:
        return None
    return sink.add(arr)


def pack_route(kinds: list[str], codes: np.ndarray, indices: np.ndarray,
               points: np.ndarray) -> dict | None:
    """A route's waypoints as binary arrays while an :class:`ArraySink` is active
    (``{"kinds": [...], "codes": ref, "indices": ref, "points": ref}``), else None (the
    route writes its JSON list); ``kinds`` names the codes."""
    sink = _SINK.get()
    if sink is None or len(codes) * 4 < SIDECAR_MIN_SIZE:
        return None
    return {"kinds": list(kinds), "codes": sink.add(codes), "indices": sink.add(indices),
            "points": sink.add(points)}


def non_number_in(value: Any) -> str | None:
    """:func:`tourplan.checks.non_number` for a JSON list or a binary array: where ``value``
    holds something that is not a number (an array whose dtype is not integer or float,
    booleans included), or None."""
    if isinstance(value, np.ndarray):
        return None if value.dtype.kind in "iuf" else f" (an array of {value.dtype})"
    return non_number(value)


def to_jsonable(obj: Any) -> Any:
    """Convert numpy arrays, scalars, enums, tuples and ``to_dict`` objects into JSON values."""
    if isinstance(obj, np.ndarray):
        ref = _sunk(obj)
        if ref is not None:
            return ref
        # a numeric array's tolist() holds Python numbers already: no walk over them
        return obj.tolist() if obj.dtype.kind in "biuf" else to_jsonable(obj.tolist())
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

    ``value`` may also be a numpy array (from a file's binary part), checked the same way.
    Raises ValueError saying what is wrong (the caller names the field and the file).
    """
    if isinstance(value, np.ndarray):
        kinds = "iu" if integer else "iuf"
        if value.size and value.dtype.kind not in kinds:
            raise ValueError("must hold integers" if integer and value.dtype.kind == "f"
                             else f"must hold numbers only, got {value.dtype}")
        if value.dtype.kind not in kinds:  # empty of another dtype: as an empty JSON list
            value = value.astype(float)
        if value.dtype.kind == "f" and not np.isfinite(value).all():
            raise ValueError("must hold finite numbers")
        return value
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


def json_chunks(head: dict, key: str, items: Iterable) -> Iterator[str]:
    """``json.dumps({**head, key: list(items)}, indent=1, allow_nan=False) + "\\n"`` in
    pieces, one per item, so a GeoJSON of a million features is written feature by
    feature (byte for byte the same text; ``key`` comes last, as in the dict)."""
    if key in head:
        raise ValueError(f"json_chunks: {key!r} is both in head and the streamed key")
    text = json.dumps({**head, key: []}, indent=1, allow_nan=False)
    yield text[:-len("[]\n}")]
    first = True
    for item in items:
        body = json.dumps(item, indent=1, allow_nan=False).replace("\n", "\n  ")
        yield ("[\n  " if first else ",\n  ") + body
        first = False
    yield ("[]" if first else "\n ]") + "\n}\n"
