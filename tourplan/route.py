"""Routes: the waypoints a robot travels through, in order."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["Kind", "Waypoint", "Route"]


class Kind(enum.Enum):
    """What a waypoint of a route is."""

    START = "start"
    """The start and end ``s`` (index 0)."""

    SERVICE = "service"
    """A service location; its index points into ``Plan.locations``."""

    STATION = "station"
    """A charging station; its index points into ``Instance.stations``."""

    VIA = "via"
    """A bend point of a path around no-fly zones (:mod:`tourplan.zones`): neither a
    location nor a station, index -1."""


_KINDS = (Kind.START, Kind.SERVICE, Kind.STATION, Kind.VIA)
_CODE = {kind: code for code, kind in enumerate(_KINDS)}


class Waypoint(NamedTuple):
    """One waypoint: its kind, its index (see :class:`Kind`) and its coordinates."""

    kind: Kind
    index: int
    x: float
    y: float


@dataclass(frozen=True, eq=False)
class Route:
    """Waypoints in travel order, stored as parallel read-only arrays.

    Attributes
    ----------
    codes
        ``(w,)`` int8 kind codes (0 start, 1 service, 2 station, 3 via).
    indices
        ``(w,)`` index of each waypoint among its kind.
    points
        ``(w, 2)`` coordinates.
    """

    codes: np.ndarray
    indices: np.ndarray
    points: np.ndarray

    def __post_init__(self):
        for name, dtype in (("codes", np.int8), ("indices", np.intp), ("points", float)):
            arr = np.array(getattr(self, name), dtype=dtype, copy=True)
            if name == "points":
                arr = arr.reshape(-1, 2)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if not (len(self.codes) == len(self.indices) == len(self.points)):
            raise ValueError("Route: codes, indices and points must have the same length")
        if len(self.codes) and (self.codes.min() < 0 or self.codes.max() >= len(_KINDS)):
            raise ValueError(f"Route: kind codes must be in 0..{len(_KINDS) - 1}")

    @classmethod
    def from_waypoints(cls, waypoints) -> Route:
        """Build from ``(kind, index, x, y)`` tuples (kind a :class:`Kind` or its value)."""
        wps = [Waypoint(Kind(k), int(i), float(x), float(y)) for k, i, x, y in waypoints]
        return cls(
            codes=[_CODE[w.kind] for w in wps],
            indices=[w.index for w in wps],
            points=[(w.x, w.y) for w in wps],
        )

    @classmethod
    def from_json(cls, value) -> Route:
        """From the JSON list ``[[kind, index, x, y], ...]``, checking every entry's types
        (no booleans or strings for numbers, finite coordinates); ValueError says which."""
        if isinstance(value, dict):
            return cls._from_arrays(value)
        if not isinstance(value, list):
            raise ValueError("route must be a list of [kind, index, x, y]")
        for t, w in enumerate(value):
            if (not isinstance(w, list) or len(w) != 4 or not isinstance(w[0], str)
                    or isinstance(w[1], bool) or not isinstance(w[1], int)
                    or any(isinstance(c, bool) or not isinstance(c, (int, float))
                           for c in w[2:])):
                raise ValueError(f"route[{t}] must be [kind, index, x, y]")
            if not all(np.isfinite(w[2:])):
                raise ValueError(f"route[{t}] has non-finite coordinates")
        return cls.from_waypoints(value)

    def __len__(self) -> int:
        return len(self.codes)

    def __iter__(self):
        for c, i, (x, y) in zip(self.codes.tolist(), self.indices.tolist(),
                                self.points.tolist(), strict=True):
            yield Waypoint(_KINDS[c], i, x, y)

    def __getitem__(self, t: int) -> Waypoint:
        x, y = self.points[t]
        return Waypoint(_KINDS[int(self.codes[t])], int(self.indices[t]), float(x), float(y))

    def kinds(self) -> list[Kind]:
        """The kind of each waypoint."""
        return [_KINDS[c] for c in self.codes.tolist()]

    def mask(self, kind: Kind) -> np.ndarray:
        """Boolean mask of the waypoints of ``kind``."""
        return self.codes == _CODE[kind]

    def segments(self) -> np.ndarray:
        """Lengths of the ``w - 1`` straight segments between consecutive waypoints."""
        return np.hypot(*np.diff(self.points, axis=0).T)

    @property
    def length(self) -> float:
        """Total length travelled."""
        return float(self.segments().sum())

    def to_dict(self) -> dict:
        """JSON form: a list of ``[kind, index, x, y]`` (binary arrays instead while a file
        with a binary part is written: :func:`tourplan.serial.pack_route`)."""
        from .serial import pack_route

        packed = pack_route([k.value for k in _KINDS], self.codes, self.indices, self.points)
        if packed is not None:
            return {"waypoints": packed}
        return {"waypoints": [[w.kind.value, w.index, w.x, w.y] for w in self]}

    @classmethod
    def _from_arrays(cls, value: dict) -> Route:
        """From the binary form :func:`tourplan.serial.pack_route` writes, checked as
        :meth:`from_json` checks a list: ValueError says what is wrong."""
        if set(value) != {"kinds", "codes", "indices", "points"}:
            raise ValueError("route must be a list of [kind, index, x, y] or an object of "
                             "kinds, codes, indices and points")
        kinds = value["kinds"]
        if not isinstance(kinds, list) or not all(isinstance(k, str) for k in kinds):
            raise ValueError("route kinds must be a list of strings")
        try:
            table = np.array([_CODE[Kind(k)] for k in kinds] or [0], dtype=np.int8)
        except ValueError as exc:
            raise ValueError(f"route kinds: {exc}") from None
        codes, indices, points = (value[k] for k in ("codes", "indices", "points"))
        for name, arr, kinds_ok in (("codes", codes, "iu"), ("indices", indices, "iu"),
                                    ("points", points, "iuf")):
            if not isinstance(arr, np.ndarray) or arr.dtype.kind not in kinds_ok:
                raise ValueError(f"route {name} must be an array of "
                                 f"{'integers' if kinds_ok == 'iu' else 'numbers'}")
        if codes.ndim != 1 or indices.shape != codes.shape or points.shape != (len(codes), 2):
            raise ValueError(f"route codes {codes.shape}, indices {indices.shape} and points "
                             f"{points.shape} must be (w,), (w,) and (w, 2)")
        if len(codes) and (codes.min() < 0 or codes.max() >= len(kinds)):
            raise ValueError(f"route codes must be in 0..{len(kinds) - 1}")
        if not np.isfinite(points).all():
            raise ValueError(f"route[{int(np.flatnonzero(~np.isfinite(points).all(1))[0])}] "
                             f"has non-finite coordinates")
        return cls(codes=table[codes], indices=indices, points=points)

    @classmethod
    def from_dict(cls, data) -> Route:
        """Inverse of :meth:`to_dict`."""
        return cls.from_waypoints(data["waypoints"])
