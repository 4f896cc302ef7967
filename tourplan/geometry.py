"""Planar geometry shared by every stage: validation, distances, coverage tolerance.

Coverage tolerance
------------------
Points often lie exactly on a disk's boundary (a cell corner of the grid
cover, the two POIs defining an exact candidate centre), where floating-point
rounding decides the comparison.  tourplan therefore counts a point ``p`` as
covered by a disk of radius ``r`` centred at ``c`` when

    ``|p - c| <= r + coverage_tolerance(r, scale)``,
    ``coverage_tolerance(r, scale) = 1e-9 * r + 64 * eps * scale``,

where ``eps`` is the double-precision machine epsilon and ``scale`` the
largest absolute coordinate involved.  The first term absorbs the rounding
of the geometry (square roots, circle intersections); the second the
rounding of coordinates far from the origin.  Inputs whose coordinates are so
large relative to ``r`` that the second term would exceed ``1e-6 * r`` are
rejected (:data:`MAX_SCALE_RATIO`): there, distances of the order of ``r``
cannot be resolved in double precision.

Range of numbers
----------------
Every coordinate must satisfy ``|x| <= MAX_COORD`` (``1e150``), so that a
squared distance ``dx^2 + dy^2`` can never overflow (``(2e150)^2 * 2 < 1.8e308``);
lengths (radius, budget) must lie in ``[MIN_LENGTH, MAX_COORD]``
(``MIN_LENGTH = 1e-150``, so their squares never underflow to 0), and the
budget must be within ``MAX_LENGTH_RATIO`` (``1e12``) of the radius either
way: beyond that one of the two is below the rounding of the other.
:func:`check_time_limit` is the one check of every solver's ``time_limit``.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.spatial.distance import cdist

__all__ = [
    "as_points",
    "as_point",
    "check_positive",
    "check_radius",
    "radii_of",
    "radius_text",
    "coverage_tolerance",
    "coordinate_scale",
    "instance_scale",
    "position_tolerance",
    "check_scale",
    "distance_matrix",
    "MAX_SCALE_RATIO",
    "MAX_COORD",
    "MIN_LENGTH",
    "MAX_LENGTH_RATIO",
    "check_length",
    "check_ratio",
]

REL_TOL = 1e-9
EPS = np.finfo(float).eps
MAX_SCALE_RATIO = 1e-6 / (64 * EPS)  # ~7e7: max |coordinate| / r that is resolved
MAX_COORD = 1e150  # squared distances of such coordinates stay finite
MIN_LENGTH = 1e-150  # squared lengths stay > 0
MAX_LENGTH_RATIO = 1e12  # budget / radius (and radius / budget) that is resolved


def as_points(value, name: str, *, min_rows: int = 0, copy: bool = True) -> np.ndarray:
    """Validate ``value`` as an ``(n, 2)`` finite float array and return a read-only copy
    (with ``copy=False``, a read-only view of a float64 ``(n, 2)`` ndarray that passes: the
    caller's array is not copied, and cannot be written through the view).

    Raises
    ------
    ValueError
        Naming ``name`` and the offending value: wrong shape, too few rows,
        non-numeric or non-finite entries.
    """
    if (not copy and type(value) is np.ndarray and value.dtype == np.float64 and value.ndim == 2
            and value.shape[1] == 2 and value.shape[0] >= max(min_rows, 1)
            and coordinate_scale(value) <= MAX_COORD):  # finite and in range (NaN fails)
        view = value.view()
        view.setflags(write=False)
        return view
    _refuse_text(value, name, "an array of (x, y) numbers")
    _refuse_text(value, name, "an (x, y) pair of numbers")
    try:
        arr = np.array(value, dtype=float, copy=True)
    except OverflowError:
        raise ValueError(f"{name} holds a number out of range (coordinates must be at most "
                         f"{MAX_COORD:g} in absolute value)") from None
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of (x, y) numbers, got {_short(value)}") from exc
    if arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (n, 2), got shape {arr.shape}")
    if arr.shape[0] < min_rows:
        raise ValueError(f"{name} needs at least {min_rows} point(s), got {arr.shape[0]}")
    if not np.isfinite(arr).all():
        bad = ~np.isfinite(arr).all(axis=1)
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"{name}[{i}] is not finite: ({arr[i, 0]!r}, {arr[i, 1]!r})"
            + (f" ({int(bad.sum())} such rows)" if bad.sum() > 1 else "")
        )
    _check_magnitude(arr, name)
    arr.setflags(write=False)
    return arr


def _refuse_text(value, name: str, what: str) -> None:
    """Strings and booleans are not coordinates, although ``float()`` would take them."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError, OverflowError):
        return  # ragged or huge: the float conversion reports it
    if raw.dtype.kind in "USb" or (raw.dtype.kind == "O" and any(
            isinstance(v, (str, bytes, bool, np.bool_)) for v in raw.reshape(-1)[:10**6])):
        raise ValueError(f"{name} must be {what}, got {_short(value)} (text or booleans)")


def _check_magnitude(arr: np.ndarray, name: str) -> None:
    if arr.size and np.abs(arr).max() > MAX_COORD:
        flat = np.abs(arr).reshape(len(arr), -1).max(axis=1) if arr.ndim > 1 else np.abs(arr)
        i = int(np.argmax(flat > MAX_COORD))
        where = f"{name}[{i}]" if arr.ndim > 1 else name
        row = arr[i] if arr.ndim > 1 else arr
        raise ValueError(f"{where} = {tuple(float(v) for v in row)} is out of "
                         f"range: coordinates must be at most {MAX_COORD:g} in absolute value "
                         f"(beyond, squared distances overflow)")


def as_point(value, name: str) -> np.ndarray:
    """Validate one finite ``(x, y)`` point; return a read-only array of shape (2,)."""
    try:
        arr = np.array(value, dtype=float, copy=True)
    except OverflowError:
        raise ValueError(f"{name} holds a number out of range (coordinates must be at most "
                         f"{MAX_COORD:g} in absolute value)") from None
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an (x, y) pair of numbers, got {_short(value)}") from exc
    if arr.shape != (2,):
        raise ValueError(f"{name} must be an (x, y) pair, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} is not finite: ({arr[0]!r}, {arr[1]!r})")
    _check_magnitude(arr, name)
    arr.setflags(write=False)
    return arr


def check_positive(value, name: str) -> float:
    """Return ``value`` as a float, raising ValueError unless it is a finite number > 0.

    Booleans and strings are refused (``float("7")`` and ``float(True)`` would
    silently accept them); integers too large for a float are out of range.
    """
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ValueError(f"{name} must be a number, got {_short(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise ValueError(f"{name} is out of range: {str(value)[:40]}...") from None
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number, got {_short(value)}") from exc
    if not np.isfinite(x) or x <= 0:
        raise ValueError(f"{name} must be finite and > 0, got {x!r}")
    return x


def check_length(value, name: str) -> float:
    """A positive length usable in squared distances: finite, in ``[MIN_LENGTH, MAX_COORD]``."""
    x = check_positive(value, name)
    if not (MIN_LENGTH <= x <= MAX_COORD):
        raise ValueError(f"{name} = {x!r} is out of range: lengths must lie in "
                         f"[{MIN_LENGTH:g}, {MAX_COORD:g}] (their squares must neither "
                         f"overflow nor underflow)")
    return x


def check_radius(value, n: int | None, name: str = "radius") -> float | np.ndarray:
    """One radius (a float) or one per POI (a read-only ``(n,)`` float array), validated.

    Every radius must pass :func:`check_length`; an array must have ``n``
    entries (any length when ``n`` is None).  An array whose entries are all
    equal becomes that one float, so a uniform instance has one form only.
    """
    if np.ndim(value) == 0:
        return check_length(value, name)
    if isinstance(value, (str, bytes)):
        raise ValueError(f"{name} must be a number or one number per POI, got {_short(value)}")
    if np.ndim(value) != 1:
        raise ValueError(f"{name} must be a number or a 1-D sequence of one radius per POI, "
                         f"got shape {np.shape(value)}")
    arr = list(value)
    if n is not None and len(arr) != n:
        raise ValueError(f"{name} has {len(arr)} radii for {n} POIs")
    if len(arr) == 0:
        raise ValueError(f"{name} is empty")
    if isinstance(value, np.ndarray) and value.dtype.kind in "iuf":
        out = value.astype(float)
    else:
        bad = next((i for i, v in enumerate(arr)
                    if isinstance(v, (bool, np.bool_, str, bytes)) or np.ndim(v) != 0), None)
        if bad is not None:
            check_length(arr[bad], f"{name}[{bad}]")  # raises, naming the entry
        try:
            out = np.array(arr, dtype=float)
        except (TypeError, ValueError):
            out = np.array([check_length(v, f"{name}[{i}]") for i, v in enumerate(arr)])
    wrong = ~((out >= MIN_LENGTH) & (out <= MAX_COORD))  # NaN, inf, <= 0, out of range
    if wrong.any():
        i = int(np.flatnonzero(wrong)[0])
        check_length(arr[i], f"{name}[{i}]")  # raises, naming the entry
    if (out == out[0]).all():
        return float(out[0])
    out.setflags(write=False)
    return out


def radii_of(radius: float | np.ndarray, n: int) -> np.ndarray:
    """The ``(n,)`` radii of ``radius`` (one number broadcast, or the per-POI array)."""
    return np.broadcast_to(np.asarray(radius, dtype=float), (n,))


def radius_text(radius: float | np.ndarray) -> str:
    """``radius`` for messages: ``"1.5"``, or ``"0.5-2 (per POI)"`` for per-POI radii."""
    if np.ndim(radius) == 0:
        return f"{float(radius):g}"
    return f"{float(np.min(radius)):g}-{float(np.max(radius)):g} (per POI)"


def check_ratio(a: float, b: float, name_a: str, name_b: str) -> None:
    """Raise ValueError when ``a / b`` or ``b / a`` exceeds :data:`MAX_LENGTH_RATIO`."""
    ratio = max(a / b, b / a)
    if not ratio <= MAX_LENGTH_RATIO:
        raise ValueError(f"{name_a} = {a!r} and {name_b} = {b!r} are {ratio:.3g} x apart, more "
                         f"than {MAX_LENGTH_RATIO:g}: one is below the rounding of the other; "
                         f"rescale the instance")


def check_scale(points: np.ndarray, radius: float, name: str = "points") -> float:
    """Return the coordinate scale of ``points``; reject scales that ``radius`` cannot resolve."""
    scale = coordinate_scale(points)
    if scale > MAX_SCALE_RATIO * radius:
        raise ValueError(
            f"{name} has coordinates up to {scale:.3g}, more than {MAX_SCALE_RATIO:.3g} x the "
            f"radius {radius!r}: distances of the order of the radius cannot be resolved in double "
            f"precision; translate the points towards the origin or rescale them"
        )
    return scale


def coordinate_scale(*arrays: np.ndarray) -> float:
    """Largest absolute coordinate over ``arrays`` (0 for none): the ``scale`` of
    :func:`coverage_tolerance`."""
    return max((_abs_max(a) for a in arrays if np.size(a)), default=0.0)


# Float arrays of at least this many numbers take the compiled, parallel reduction (numpy's
# ``np.abs(a).max()`` first writes a temporary as large as the array).
LARGE_ARRAY = 1 << 18


def _abs_max(a) -> float:
    """``float(np.abs(a).max())`` (NaN if any entry is NaN)."""
    if (type(a) is np.ndarray and a.dtype == np.float64 and a.size >= LARGE_ARRAY
            and a.flags.c_contiguous):
        flat = a.reshape(-1)
        flat.setflags(write=False)  # compiled for read-only arrays only
        return float(_abs_max_kernel(flat))
    return float(np.abs(a).max())


@numba.njit(cache=True, parallel=True)
def _abs_max_kernel(flat):
    n = flat.size
    nc = (n + 65535) >> 16
    top = np.zeros(nc)
    nan = np.zeros(nc, np.bool_)
    for c in numba.prange(nc):
        mx = 0.0
        for t in range(c << 16, min(n, (c + 1) << 16)):
            v = abs(flat[t])
            if v > mx:
                mx = v
            elif v != v:
                nan[c] = True
        top[c] = mx
    return np.nan if nan.any() else top.max()


def instance_scale(inst) -> float:
    """The coordinate scale of an instance: its POIs, stations and start (never a plan's own
    waypoints or locations, which a forged plan could place far away to widen every
    tolerance)."""
    return coordinate_scale(inst.pois, inst.stations, inst.start)


def position_tolerance(inst) -> float:
    """Slack allowed between a waypoint and the point it claims to be (``s``, a station, a
    service location): ``64 eps`` times the larger of the instance's scale and radius
    (legitimate waypoints are exact copies of those points)."""
    return 64 * EPS * max(instance_scale(inst), float(np.max(inst.radius)))


def coverage_tolerance(radius: float, scale: float = 0.0) -> float:
    """Slack allowed when testing ``|p - c| <= radius`` (see the module docstring)."""
    return REL_TOL * radius + 64 * EPS * scale


def distance_matrix(a: np.ndarray, b: np.ndarray | None = None) -> np.ndarray:
    """Euclidean distances between the rows of ``a`` and of ``b`` (default ``a``)."""
    return cdist(a, a if b is None else b)


def _short(value) -> str:
    """``repr(value)``, cut to 80 characters (for error messages)."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
