"""The result types every solver returns, heuristic or exact.

All solvers return a subclass of :class:`Result`: a cost, the best lower
bound they proved (``None`` where they prove none), a :class:`Status`, the
wall-clock runtime and the method's registry name.  ``gap`` follows
python-mip's ``objective_bound`` convention, ``|cost - bound| / |cost|``.
"""

from __future__ import annotations

import enum
import time
import weakref
from dataclasses import dataclass, field, fields

import numpy as np

from .checks import is_number
from .errors import FormatError
from .geometry import check_radius
from .route import Route
from .serial import FORMAT_VERSION, check_header, decode_array, number, to_jsonable

__all__ = ["Status", "Result", "CoverResult", "TourResult", "EnergyResult", "RelocateResult",
           "BoundResult", "Stopwatch"]


class Status(enum.Enum):
    """How a solver ended."""

    OPTIMAL = "optimal"
    """A solution was found and proven optimal: ``bound == cost`` (up to tolerance)."""

    FEASIBLE = "feasible"
    """A valid solution was found; no proof of optimality (all heuristics)."""

    TIME_LIMIT = "time_limit"
    """The time limit stopped the solver; the best solution and bound found are returned."""

    NO_SOLUTION = "no_solution"
    """The time limit stopped the solver before any solution was found; only a bound may exist."""

    INFEASIBLE = "infeasible"
    """The instance provably has no solution."""

    @property
    def has_solution(self) -> bool:
        """True when the result carries a usable solution."""
        return self in (Status.OPTIMAL, Status.FEASIBLE, Status.TIME_LIMIT)


def relative_gap(cost: float | None, bound: float | None) -> float | None:
    """``|cost - bound| / |cost|``; 0 when both are 0, None when either is missing."""
    if cost is None or bound is None:
        return None
    if cost == bound:
        return 0.0
    if cost == 0:
        return float("inf")
    return abs(cost - bound) / abs(cost)


@dataclass(frozen=True, kw_only=True, eq=False)
class Result:
    """Fields shared by every solver's result.

    Attributes
    ----------
    cost
        Objective value of the returned solution (None when there is none).
    bound
        Best proven lower bound on the optimum, or None where the method proves none.
    status
        How the solver ended, see :class:`Status`.
    runtime
        Wall-clock seconds spent in the solver.
    method
        Registry name of the method that produced the result.
    """

    cost: float | None
    bound: float | None = None
    status: Status = Status.FEASIBLE
    runtime: float = 0.0
    method: str = ""

    FORMAT = "tourplan.result"
    _WITH_SOLUTION = ("cost",)  # fields a result with a solution must give (not null)

    @property
    def gap(self) -> float | None:
        """Relative gap ``|cost - bound| / |cost|`` (None without a bound)."""
        return relative_gap(self.cost, self.bound)

    def __repr__(self) -> str:
        size = ""
        for attr in ("centres", "order", "locations", "route"):
            v = getattr(self, attr, None)
            if v is not None and hasattr(v, "__len__"):
                size = f"{len(v)} {attr}, "
                break
        return f"{type(self).__name__}({size}{self.summary()})"

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        """JSON-ready form with ``format`` and ``version`` (see :meth:`from_dict`)."""
        out = {"format": self.FORMAT, "version": FORMAT_VERSION}
        for f in fields(self):
            out[f.name] = to_jsonable(getattr(self, f.name))
        return out

    @classmethod
    def from_dict(cls, data, where: str | None = None):
        """Inverse of :meth:`to_dict`; FormatError names the field that is wrong."""
        where = where or cls.FORMAT
        check_header(data, cls.FORMAT, where)
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names - {"format", "version"})
        if unknown:
            raise FormatError(f"{where}: unknown field(s) {', '.join(map(repr, unknown))}")
        missing = sorted(f.name for f in fields(cls) if f.name not in data and _required(f))
        if missing:
            raise FormatError(f"{where}: missing field(s) {', '.join(map(repr, missing))}")
        kw = {}
        for f in fields(cls):
            if f.name not in data:
                continue
            value = data[f.name]
            if value is None and not _nullable(f):
                raise FormatError(f"{where}: field {f.name!r} is null; it must be "
                                  f"{_WHAT.get(f.name, 'an array')}")
            try:
                kw[f.name] = _decode(cls, f.name, value)
            except (TypeError, ValueError, OverflowError) as exc:
                if isinstance(exc, FormatError):
                    raise
                raise FormatError(f"{where}: field {f.name!r}: {exc}") from None
        status = kw.get("status", Status.FEASIBLE)
        if status.has_solution:
            # the solution's own fields may be null only in a result without a solution
            for name in cls._WITH_SOLUTION:
                if kw.get(name) is None:
                    raise FormatError(f"{where}: field {name!r} is null, but status "
                                      f"{status.value!r} claims a solution")
        try:
            return cls(**kw)
        except (TypeError, ValueError) as exc:
            raise FormatError(f"{where}: {exc}") from None

    def _repr_html_(self) -> str:
        """A notebook's view: one table row of method, cost, bound, gap, status and time."""
        from html import escape

        gap = "-" if self.gap is None else f"{100 * self.gap:.2f}%"
        cells = (type(self).__name__, self.method or "?", _fmt(self.cost),
                 "-" if self.bound is None else _fmt(self.bound), gap, self.status.value,
                 f"{self.runtime:.3f}")
        head = ("result", "method", "cost", "bound", "gap", "status", "time (s)")
        return ("<table><thead><tr>" + "".join(f"<th>{h}</th>" for h in head)
                + "</tr></thead><tbody><tr>"
                + "".join(f"<td>{escape(str(c))}</td>" for c in cells) + "</tr></tbody></table>")

    def summary(self) -> str:
        """One line: method, cost, bound, gap, status and runtime."""
        parts = [f"{self.method or '?'}: cost {_fmt(self.cost)}"]
        if self.bound is not None:
            parts.append(f"bound {_fmt(self.bound)}")
            parts.append(f"gap {100 * self.gap:.2f}%")
        parts.append(self.status.value)
        parts.append(f"{self.runtime:.3f} s")
        return ", ".join(parts)


def _is_number(x) -> bool:
    return is_number(x) or isinstance(x, BoundResult)


_METADATA = ("runtime", "method", "status", "radius")
"""Fields a result file may leave out (defaults: 0 s, no name, feasible, radius not given);
every other field that cannot be None must be present."""

_WHAT = {"status": "one of " + ", ".join(s.value for s in Status), "method": "a string",
         "model": "a string", "runtime": "a number",
         "radius": "a number or an array of numbers",
         "pulled": "an integer", "dropped": "an integer", "iterations": "an integer",
         "unservable": "a list of objects"}


def _nullable(f) -> bool:
    """A field whose type admits None (``float | None``; ``route``, None without a solution)."""
    return "None" in str(f.type) or f.default is None


def _required(f) -> bool:
    return f.name not in _METADATA and not _nullable(f) or f.name == "cost"


def _decode(cls, name: str, value):
    """One field of a result's JSON form, checked for its type."""
    if name == "status":
        return Status(value)
    if name == "radius" and isinstance(value, list):  # per-POI radii
        return check_radius([number(v, f"radius[{i}]") for i, v in enumerate(value)], None)
    if name in ("cost", "bound", "runtime", "radius", "input_cost"):
        return number(value, name, allow_none=name in ("cost", "bound", "input_cost"))
    if name in ("pulled", "dropped", "iterations"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"must be an integer, got {value!r:.60}")
        return value
    if name == "energy":
        return None if value is None else EnergyResult.from_dict(value, where="energy")
    if name == "unservable":
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise ValueError("must be a list of objects")
        return tuple(value)
    if name in ("method", "model"):
        if not isinstance(value, str):
            raise ValueError(f"must be a string, got {value!r:.60}")
        return value
    if name == "route":
        if value is None:
            return None
        if not isinstance(value, dict) or set(value) != {"waypoints"}:
            raise ValueError("must be an object {'waypoints': [[kind, index, x, y], ...]}")
        return Route.from_json(value["waypoints"])
    if value is None:
        return None
    return decode_array(value, integer=name in ("assignment", "order"))


def _fmt(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.6g}" if not float(x).is_integer() else f"{int(x)}"


def _readonly(a, dtype, shape_tail: tuple[int, ...] = ()) -> np.ndarray:
    ref = _OWN.get(id(a))
    if ref is not None and ref() is a and a.dtype == dtype:
        return a  # a read-only array no one else holds (a result's, given to another)
    arr = np.array(a, dtype=dtype, copy=True)
    if arr.size == 0:
        arr = arr.reshape((0, *shape_tail))
    return _own(arr)


# The arrays results hold without a copy: those _readonly copied, and those a method gave
# with :func:`_own`.  A result made from another's arrays (``dataclasses.replace``, as the
# registry stamps a method's result) takes them as they are.
_OWN: dict[int, weakref.ref] = {}


def _own(arr: np.ndarray) -> np.ndarray:
    """Make ``arr`` read-only and let results take it without a copy; only for a new array
    that no one else holds (no view of it exists)."""
    arr.setflags(write=False)
    key = id(arr)
    _OWN[key] = weakref.ref(arr, lambda _, key=key: _OWN.pop(key, None))
    return arr


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class CoverResult(Result):
    """A set of disk centres covering a point set.

    Attributes
    ----------
    centres
        ``(m, 2)`` read-only array of disk centres, in the order the method placed them.
    assignment
        ``(n,)`` read-only int array: index into ``centres`` of the disk serving each point.
    radius
        The disk radius the cover was computed for: one number, or the
        read-only ``(n,)`` per-POI radii.
    cost
        Number of disks, ``m``.
    """

    centres: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    assignment: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.intp))
    radius: float | np.ndarray = float("nan")

    FORMAT = "tourplan.cover"

    def __post_init__(self):
        object.__setattr__(self, "centres", _readonly(self.centres, float, (2,)))
        object.__setattr__(self, "assignment", _readonly(self.assignment, np.intp))

    def __len__(self) -> int:
        return len(self.centres)


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class TourResult(Result):
    """A closed tour through points ``0..m-1``.

    Attributes
    ----------
    order
        Read-only int array of length ``m + 1``: a permutation of ``0..m-1``
        starting at 0, followed by 0 again (closed).
    cost
        Tour length under the metric the tour was computed for.
    """

    order: np.ndarray = field(default_factory=lambda: np.zeros(1, dtype=np.intp))

    FORMAT = "tourplan.tour"

    def __post_init__(self):
        object.__setattr__(self, "order", _readonly(self.order, np.intp))


class Stopwatch:
    """Context manager measuring wall-clock seconds (``perf_counter``)."""

    def __enter__(self) -> Stopwatch:
        self._t0 = time.perf_counter()
        self.elapsed = 0.0
        return self

    def __exit__(self, *exc) -> None:
        self.elapsed = time.perf_counter() - self._t0

    @property
    def now(self) -> float:
        """Seconds since the stopwatch started (also inside the block)."""
        return time.perf_counter() - self._t0


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class EnergyResult(Result):
    """The energy stage's result: the full route of a fixed tour order.

    Attributes
    ----------
    route
        Waypoints in travel order (start, services, stations), see :class:`~tourplan.route.Route`.
    legs
        Read-only array: routed length of each leg between consecutive tour
        locations (``len(order) - 1`` legs).
    model
        The energy model the route satisfies (``"leg"`` or ``"battery"``).
    order
        The closed order flown (over ``0..m``, 0 the start) when the method
        chose the order itself (``battery-search``, the exact models); None when
        it flew the order it was given.
    cost
        Total route length.
    """

    route: object = None
    legs: np.ndarray = field(default_factory=lambda: np.empty(0))
    model: str = "leg"
    order: np.ndarray | None = None

    FORMAT = "tourplan.energy"
    _WITH_SOLUTION = ("cost", "route")

    def __post_init__(self):
        object.__setattr__(self, "legs", _readonly(self.legs, float))
        if self.order is not None:
            object.__setattr__(self, "order", _readonly(self.order, np.intp))


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class RelocateResult(Result):
    """Service locations moved inside their coverage regions, and the order through them.

    Attributes
    ----------
    locations
        ``(m, 2)`` read-only array of the moved service locations (``m`` may be
        smaller than the input's when locations were dropped).
    assignment
        ``(n,)`` read-only int array: index into ``locations`` serving each POI.
    order
        Closed order over ``0..m`` (0 the start) through the moved locations.
    cost
        Length of the tour (or routed length, see the method) after relocation.
    """

    locations: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    assignment: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.intp))
    order: np.ndarray = field(default_factory=lambda: np.zeros(1, dtype=np.intp))

    FORMAT = "tourplan.relocate"

    def __post_init__(self):
        object.__setattr__(self, "locations", _readonly(self.locations, float, (2,)))
        object.__setattr__(self, "assignment", _readonly(self.assignment, np.intp))
        object.__setattr__(self, "order", _readonly(self.order, np.intp))


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class BoundResult:
    """A lower bound on an optimum: its value, how it was found, and whether it is complete.

    ``float(bound)`` is its value, so a BoundResult compares and formats like a
    number (``f"{bound:.2f}"``).

    Attributes
    ----------
    value
        The proven lower bound.
    method
        The bound's name (``"lp"``, ``"packing"``, ``"held-karp"``, ...).
    runtime
        Wall-clock seconds.
    status
        OPTIMAL when the bounding problem was solved to completion, TIME_LIMIT
        when a time limit stopped it (``value`` is still a valid bound).

    Examples
    --------
    >>> b = BoundResult(value=12.3456, method="lp")
    >>> f"{b:.2f}", b <= 12.5, float(b)
    ('12.35', True, 12.3456)
    """

    value: float
    method: str = ""
    runtime: float = 0.0
    status: Status = Status.OPTIMAL

    FORMAT = "tourplan.bound"

    def __float__(self) -> float:
        return float(self.value)

    def __format__(self, spec: str) -> str:
        """Format like its value: ``f"{bound:.2f}"``; an empty spec gives ``str(bound)``."""
        return format(float(self), spec) if spec else str(self)

    # a bound compares like its value, so ``bound <= cost`` reads as it should
    def __eq__(self, other):
        return float(self) == float(other) if _is_number(other) else NotImplemented

    def __lt__(self, other):
        return float(self) < float(other) if _is_number(other) else NotImplemented

    def __le__(self, other):
        return float(self) <= float(other) if _is_number(other) else NotImplemented

    def __gt__(self, other):
        return float(self) > float(other) if _is_number(other) else NotImplemented

    def __ge__(self, other):
        return float(self) >= float(other) if _is_number(other) else NotImplemented

    __hash__ = None

    def to_dict(self) -> dict:
        """JSON-ready form (see :meth:`from_dict`)."""
        return {"format": self.FORMAT, "version": FORMAT_VERSION, "value": self.value,
                "method": self.method, "runtime": self.runtime, "status": self.status.value}

    @classmethod
    def from_dict(cls, data, where: str | None = None) -> BoundResult:
        """Inverse of :meth:`to_dict`."""
        where = where or cls.FORMAT
        check_header(data, cls.FORMAT, where)
        unknown = sorted(set(data) - {"format", "version", "value", "method", "runtime",
                                      "status"})
        if unknown:
            raise FormatError(f"{where}: unknown field(s) {', '.join(map(repr, unknown))}")
        try:
            return cls(value=number(data.get("value"), f"{where}: value"),
                       method=str(data.get("method", "")),
                       runtime=number(data.get("runtime", 0.0), f"{where}: runtime"),
                       status=Status(data.get("status", "optimal")))
        except ValueError as exc:
            raise FormatError(f"{where}: {exc}") from None

    def __repr__(self) -> str:
        return (f"BoundResult({self.method or '?'}: {self.value:.6g}, {self.status.value}, "
                f"{self.runtime:.3f} s)")
