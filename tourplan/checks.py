"""The one place for each check that several modules need.

Each rule is written once here and imported where it is used:

- the time limit of a call (:func:`check_time_limit`);
- closed orders (:func:`is_closed_order`): a tour over ``0..n-1`` that starts
  and ends at 0 and visits every other index once;
- coverage (:func:`uncovered`): which points are farther than ``r`` (plus
  :func:`~tourplan.geometry.coverage_tolerance` at a *trusted* scale) from the
  centre serving them;
- numbers (:func:`is_number`, :func:`is_finite_number`, :func:`non_number`,
  :func:`booleans_among_numbers`): a boolean is never a number, although Python
  and numpy read ``True`` as 1;
- lengths compared with a slack relative to the instance (:func:`length_tolerance`).

This module imports nothing of tourplan but :mod:`tourplan.geometry` (core: any
module may use it).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic
from scipy.spatial import cKDTree

from .geometry import _short, coverage_tolerance

__all__ = ["check_time_limit", "MAX_TIME_LIMIT", "is_closed_order", "uncovered", "is_number",
           "is_finite_number", "non_number", "booleans_among_numbers", "length_tolerance",
           "REL_TOL"]

MAX_TIME_LIMIT = 1e9  # seconds (~32 years): larger values are a unit mistake
REL_TOL = 1e-9
"""Relative slack between a claimed and a recomputed length (see :func:`length_tolerance`)."""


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


# --------------------------------------------------------------------------- closed orders
def is_closed_order(order, n: int, *, integer: bool = False) -> bool:
    """True when ``order`` is a closed tour over ``0..n-1`` from 0: 1-D, ``n + 1`` entries,
    first and last 0, and ``order[:-1]`` a permutation of ``0..n-1``.

    With ``integer``, the entries must also be of an integer dtype (a float order such as
    ``[0., 1.5, 0.]`` is refused instead of being truncated).

    >>> is_closed_order([0, 2, 1, 0], 3), is_closed_order([0, 1, 1, 0], 3)
    (True, False)
    """
    o = np.asarray(order)
    if integer and o.size and not np.issubdtype(o.dtype, np.integer):
        return False
    return bool(o.ndim == 1 and len(o) == n + 1 and o[0] == 0 and o[-1] == 0
                and np.array_equal(np.sort(o[:-1]), np.arange(n)))


# --------------------------------------------------------------------------- coverage
def uncovered(points, centres, radius: float, *, scale: float,
              assignment=None, distances: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """The points not within ``radius`` of the centre serving them.

    A point ``p`` is covered by a centre ``c`` when ``|p - c| <= radius +
    coverage_tolerance(radius, scale)``.  ``scale`` must come from *trusted*
    coordinates (the instance's POIs, stations and start), never from the
    centres being checked: a tolerance that grows with the checked coordinates
    lets a far-away point widen it (a waypoint at ``9e11`` adds ``0.013`` to it).

    Parameters
    ----------
    points
        ``(n, 2)`` points to cover.
    centres
        ``(m, 2)`` centres.
    radius
        The coverage radius.
    scale
        Largest absolute trusted coordinate (see :func:`~tourplan.geometry.coordinate_scale`).
    assignment
        ``(n,)`` index of the centre serving each point; None: the nearest centre.
    distances
        False: ``dist`` may be None when every point is covered (from
        :data:`LARGE_CHECK` points with an assignment, the compiled check then
        writes no distances: what a caller that only wants the uncovered points
        pays).

    Returns
    -------
    bad, dist
        Indices of the uncovered points (ascending) and the distance of every
        point to its centre (``inf`` for all when there is no centre).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    if assignment is None:
        if len(c) == 0:
            dist = np.full(len(pts), np.inf)
        else:
            dist, _ = cKDTree(c).query(pts)
        lim = radius + coverage_tolerance(radius, scale)
    else:
        a = np.asarray(assignment)
        lim = radius + coverage_tolerance(radius, scale)
        if (len(pts) >= LARGE_CHECK and np.ndim(lim) == 0 and a.dtype.kind in "iu"
                and a.shape == (len(pts),)):
            args = [x.view() for x in (pts, c, a.astype(np.int64, copy=False))]
            for x in args:
                x.setflags(write=False)  # compiled for read-only arrays only
            # compiled, in parallel, without temporaries
            lim2 = float(lim) * float(lim)
            band = (lim2 * (1 - _BAND), lim2 * (1 + _BAND))
            dist = np.empty(len(pts) if distances else 0)
            count = _assigned_distances(*args, lim, *band, dist)
            if count > 0 and not distances:  # (rare) measure them all
                dist = np.empty(len(pts))
                count = _assigned_distances(*args, lim, *band, dist)
            if count >= 0:
                if count == 0:
                    return np.empty(0, np.intp), dist if distances else None
                return np.flatnonzero(~(dist <= lim)), dist
        dist = np.hypot(*(pts - c[a]).T)  # (an index out of range: numpy's error)
    return np.flatnonzero(~(dist <= lim)), dist


# Points from which :func:`uncovered` measures assigned distances in a compiled, parallel
# loop (below, numpy's temporaries cost less than starting the threads).
LARGE_CHECK = 1 << 17


# Points ahead whose assigned centre :func:`_assigned_distances` prefetches (a centre is a
# random read: a cache miss per point in a large cover).
_AHEAD = 32
# Squared distances within this relative band of the squared limit are decided by ``hypot``
# (numpy's formula); outside it the squared distance (within a few eps of the exact one; an
# overflow to inf, from a far-away centre, lies beyond the band as hypot lies beyond the
# limit; NaN falls in neither side and goes to hypot) decides the same, without the call.
_BAND = 1e-12


@intrinsic
def prefetch(typingctx, arr, row):
    """Hint the CPU to fetch ``arr[row]`` into the caches (``llvm.prefetch``; no effect on
    the result)."""
    sig = types.void(arr, row)

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        index = [args[1]] + [context.get_constant(types.intp, 0)] * (aryty.ndim - 1)
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, index, wraparound=False)
        i8p = builder.bitcast(ptr, ir.IntType(8).as_pointer())
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p.type, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
        builder.call(fn, [i8p, ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()

    return sig, codegen


@numba.njit(cache=True, parallel=True)
def _assigned_distances(pts, c, a, lim, lo, hi, dist):
    """How many points are not within ``lim`` of their centre: ``hypot(pts[i] - c[a[i]])
    <= lim`` (numpy's formula) decided by the squared distance ``q`` where ``q <= lo`` or
    ``q > hi`` (``lim^2`` times ``1 -+ _BAND``), by ``hypot`` in between; with ``n``
    entries, ``dist[i] = hypot(...)`` for every point (else ``dist`` is empty and left
    alone).  Returns -1 (``dist`` unfinished) when an index is out of ``0..len(c)-1``."""
    n = pts.shape[0]
    m = c.shape[0]
    store = dist.shape[0] == n
    nc = (n + 65535) >> 16
    bad = np.zeros(nc, np.int64)
    for k in numba.prange(nc):
        end = min(n, (k + 1) << 16)
        for i in range(k << 16, end):
            if i + _AHEAD < end:
                f = a[i + _AHEAD]
                if f >= 0 and f < m:
                    prefetch(c, f)
            j = a[i]
            if j < 0 or j >= m:
                bad[k] = -1
                break
            dx = pts[i, 0] - c[j, 0]
            dy = pts[i, 1] - c[j, 1]
            if store:
                d = np.hypot(dx, dy)
                dist[i] = d
                if not d <= lim:
                    bad[k] += 1
                continue
            q = dx * dx + dy * dy
            if q <= lo:
                continue
            if q > hi or not np.hypot(dx, dy) <= lim:
                bad[k] += 1
    return -1 if (bad < 0).any() else bad.sum()


# --------------------------------------------------------------------------- numbers
def is_number(x) -> bool:
    """True for an int or a float (Python's or numpy's), never for a boolean or a string."""
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(
        x, (bool, np.bool_))


def is_finite_number(x) -> bool:
    """True for a finite number (anything ``float()`` takes but a boolean or text)."""
    if isinstance(x, (bool, np.bool_, str, bytes)) or x is None:
        return False
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError, OverflowError):
        return False


def non_number(value) -> str | None:
    """Where a nested list holds something that is not a number (a boolean, a string, None,
    an object): ``"[3][1] = True"``, or None when every leaf is a number.

    >>> non_number([[0.0, 1], [2, True]]), non_number([[0.0, 1]])
    ('[1][1] = True', None)
    """
    stack = [value]
    while stack:  # fast pass (no paths): a plan file holds tens of thousands of numbers
        v = stack.pop()
        if type(v) is list:
            stack.extend(v)
        elif type(v) not in (int, float) and not is_number(v):
            break
    else:
        return None
    located = [(value, "")]
    while located:
        v, at = located.pop()
        if isinstance(v, list):
            located.extend((x, f"{at}[{i}]") for i, x in reversed(list(enumerate(v))))
        elif not is_number(v):
            return f"{at} = {_short(v)}" if at else _short(v)
    return None  # pragma: no cover (the fast pass found one)


def booleans_among_numbers(data) -> str | None:
    """The path of the first list in a JSON value that mixes booleans with numbers
    (``[0, true, 2]``: a corrupted numeric array, since numpy would read ``true`` as 1),
    or None.  Lone booleans (``"depot_charges": true``) are fine."""
    stack = [(data, "")]
    while stack:
        value, at = stack.pop()
        if isinstance(value, dict):
            stack.extend((v, f"{at}.{k}" if at else str(k)) for k, v in value.items())
        elif isinstance(value, list):
            kinds = {type(v) for v in value}
            if bool in kinds and kinds & {int, float}:
                return at or "the file"
            stack.extend((v, f"{at}[{i}]") for i, v in enumerate(value)
                         if isinstance(v, (list, dict)))
    return None


def length_tolerance(budget: float, value):
    """Slack between a claimed length and the recomputed one: :data:`REL_TOL` times the larger
    of the instance's budget and the length (relative to the instance, not to the plan's
    own coordinates; a planner and a replay may sum the same segments in another order).
    ``value`` may be an array (one slack per length)."""
    tol = REL_TOL * np.maximum(float(budget), np.abs(value))
    return float(tol) if np.ndim(tol) == 0 else tol
