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
        """JSON form: a list of ``[kind, index, x, y]``."""
        return {"waypoints": [[w.kind.value, w.index, w.x, w.y] for w in self]}

    @classmethod
    def from_dict(cls, data) -> Route:
        """Inverse of :meth:`to_dict`."""
        return cls.from_waypoints(data["waypoints"])
