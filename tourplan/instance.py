"""The problem instance: POIs, sensing radius, charging stations, battery budget, start."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from . import geo
from . import zones as zones_mod
from .checks import non_number
from .errors import FormatError
from .geometry import (
    as_point,
    as_points,
    check_length,
    check_positive,
    check_radius,
    check_ratio,
    check_scale,
    coordinate_scale,
    radii_of,
    radius_text,
)
from .serial import FORMAT_VERSION, check_header, non_number_in, to_jsonable

__all__ = ["Instance", "INSTANCE_FORMAT"]


def _points(value, where: str) -> np.ndarray:
    try:
        pts = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where} must be (lon, lat) numbers, got {value!r:.60}") from None
    if pts.ndim not in (1, 2) or pts.shape[-1] != 2:
        raise ValueError(f"{where} must be (lon, lat) pairs, got shape {pts.shape}")
    return pts.reshape(-1, 2)

INSTANCE_FORMAT = "tourplan.instance"
_FIELDS = ("pois", "radius", "budget", "stations", "start", "name", "reserve", "depot_charges",
           "poi_ids", "crs", "zones", "zone_buffer")

PAPER_SIDE = 50.0


@dataclass(frozen=True, kw_only=True, eq=False)
class Instance:
    """A coverage and energy-aware tour planning instance.

    Arrays are validated and stored as read-only float copies; use
    :meth:`replace` to make variants.

    Parameters
    ----------
    pois
        ``(n, 2)`` points of interest, ``n >= 1``, finite.
    radius
        Sensing radius ``r > 0``: a POI is served from any point within ``r``.
        One number, or one per POI (a sequence of ``n`` radii: POI ``i`` is
        served from within ``radius[i]``); per-POI radii that are all equal
        become one number.  :attr:`radii` always gives the ``(n,)`` array.
    budget
        Distance ``B > 0`` the robot travels on one full charge.
    stations
        ``(k, 2)`` charging stations, ``k >= 0`` (default none).
    start
        Start and end ``s`` of the tour (default the origin); the robot leaves it
        fully charged.  ``s`` is a charging station only if it is also listed in
        ``stations``.
    name
        Free-text label carried into reports and files.
    reserve
        Fraction of ``B`` that is never used, ``0 <= reserve < 1`` (default 0,
        the paper's setting): the battery model requires the charge to stay
        ``>= reserve * B``, so the usable budget is ``(1 - reserve) * B``.
    depot_charges
        When True the start ``s`` is a charging station too (as a drone's base
        usually is): a route may return to ``s`` mid-tour to recharge.
        Default False, the paper's setting.
    poi_ids
        Optional labels of the POIs (a tuple of ``n`` strings, e.g. a CSV's ``id``
        column), carried through save and load; None (default) when unnamed.
    crs
        The projected (metric) coordinate reference system the coordinates are in
        (``"EPSG:32633"`` or WKT; :mod:`tourplan.geo`), set by :meth:`from_lonlat`;
        :meth:`to_lonlat` maps points back to longitude/latitude.  None (default):
        plain planar coordinates, and numbers that look like degrees (all within
        ``[-180, 180] x [-90, 90]``, spread far smaller than the radius and the
        budget: :func:`tourplan.geo.degree_like`) are refused.
    zones
        No-fly zones (:class:`tourplan.zones.Zones`, or a list of shapely polygons or
        coordinate rings, in the instance's coordinates); None (default) for none.
        Travel is then the shortest path around the zones everywhere
        (:meth:`travel`), service locations lie outside them, and a route bends
        around them at ``via`` waypoints.
    zone_buffer
        Margin (same unit as the coordinates, ``>= 0``, default 0) every zone is grown by.

    Raises
    ------
    ValueError
        Naming the field and the bad value: non-finite coordinates, wrong shapes,
        ``radius <= 0``, ``budget <= 0``, no POIs; and numbers out of the range
        double precision resolves (:mod:`tourplan.geometry`): coordinates above
        ``1e150`` in absolute value (squared distances would overflow), radius
        or budget outside ``[1e-150, 1e150]`` or more than ``1e12`` x apart,
        coordinates more than ``~7e7`` x the radius (distances of the order of
        ``r`` are lost in their rounding); a zone that is not a valid polygon
        (naming its index), the start or a station inside a zone, and a POI whose
        disk lies wholly inside the zones (it cannot be served; naming it).

    Examples
    --------
    >>> import tourplan as tp
    >>> inst = tp.Instance(pois=[[1, 2], [3, 4]], radius=1.0, budget=10.0)
    >>> inst.n, inst.k
    (2, 0)
    """

    pois: np.ndarray
    radius: float | np.ndarray
    budget: float
    stations: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    start: np.ndarray = field(default_factory=lambda: np.zeros(2))
    name: str = ""
    reserve: float = 0.0
    depot_charges: bool = False
    poi_ids: tuple[str, ...] | None = None
    crs: str | None = None
    zones: zones_mod.Zones | None = None
    zone_buffer: float = 0.0

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "pois", as_points(self.pois, "Instance.pois", min_rows=1))
        set_(self, "radius", check_radius(self.radius, len(self.pois), "Instance.radius"))
        set_(self, "budget", check_length(self.budget, "Instance.budget"))
        r_min = self.min_radius
        check_ratio(self.budget, r_min, "Instance.budget", "Instance.radius")
        if r_min != self.max_radius:
            check_ratio(self.max_radius, r_min, "Instance.radius (largest)",
                        "Instance.radius (smallest)")
        set_(self, "stations", as_points(self.stations, "Instance.stations"))
        set_(self, "start", as_point(self.start, "Instance.start"))
        if not isinstance(self.name, str):
            raise ValueError(f"Instance.name must be a string, got {self.name!r}")
        check_scale(self.pois, r_min, "Instance.pois")
        # stations and s are routed through too: the simulator compares them with the same
        # tolerance, so they must be resolvable at the scale of the radius as well
        check_scale(self.stations, r_min, "Instance.stations")
        check_scale(self.start, r_min, "Instance.start")
        scale = coordinate_scale(self.pois, self.stations, self.start)
        if scale > 1e12 * self.budget:
            raise ValueError(f"Instance.budget = {self.budget!r} is below the rounding of "
                             f"coordinates up to {scale:.3g}; rescale the instance")
        try:
            reserve = float(self.reserve)
        except (TypeError, ValueError):
            raise ValueError(f"Instance.reserve must be a number, got {self.reserve!r}") from None
        if isinstance(self.reserve, bool) or not (0.0 <= reserve < 1.0):
            raise ValueError(f"Instance.reserve must be in [0, 1), got {self.reserve!r}")
        set_(self, "reserve", reserve)
        if not isinstance(self.depot_charges, (bool, np.bool_)):
            raise ValueError(f"Instance.depot_charges must be True or False, "
                             f"got {self.depot_charges!r}")
        set_(self, "depot_charges", bool(self.depot_charges))
        if self.poi_ids is not None:
            ids = self.poi_ids
            if isinstance(ids, (str, bytes)) or not hasattr(ids, "__len__"):
                raise ValueError(f"Instance.poi_ids must be a sequence of strings, "
                                 f"got {ids!r:.60}")
            if len(ids) != len(self.pois):
                raise ValueError(f"Instance.poi_ids has {len(ids)} ids for {len(self.pois)} "
                                 f"POIs")
            bad = next((v for v in ids if not isinstance(v, str)), None)
            if bad is not None:
                raise ValueError(f"Instance.poi_ids must hold strings, got {bad!r:.60}")
            set_(self, "poi_ids", tuple(ids))
        if self.crs is not None:
            set_(self, "crs", geo.check_crs(self.crs, "Instance.crs"))
        else:
            why = geo.degree_like(self.pois, self.stations, self.start, r_min,
                                  self.budget)
            if why is not None:
                raise ValueError(f"Instance.pois: {why}")
        if self.zones is not None or self.zone_buffer != 0.0:
            self._check_zones()

    def _check_zones(self) -> None:
        """Build :attr:`zones` and check that the start, the stations and the POIs' disks
        are outside them."""
        b = self.zone_buffer
        if isinstance(b, bool) or not isinstance(b, (int, float, np.integer, np.floating)) \
                or not (np.isfinite(b) and b >= 0):
            raise ValueError(f"Instance.zone_buffer must be a finite number >= 0, got {b!r}")
        object.__setattr__(self, "zone_buffer", float(b))
        z = zones_mod.as_zones(self.zones, self.zone_buffer, "Instance.zones")
        object.__setattr__(self, "zones", z)
        if z is None:
            return
        def where(p) -> str:
            zi = z.zone_of(p)
            return "in a pocket the zones enclose" if zi is None else f"inside zone {zi}"

        if z.inside(self.start)[0]:
            raise ValueError(f"Instance.start ({self.start[0]:.6g}, {self.start[1]:.6g}) is "
                             f"{where(self.start)}")
        for c in np.flatnonzero(z.inside(self.stations)):
            raise ValueError(f"Instance.stations[{c}] ({self.stations[c, 0]:.6g}, "
                             f"{self.stations[c, 1]:.6g}) is {where(self.stations[c])}")
        for i in z.unseen(self.pois, self.radius):
            label = f" (id {self.poi_ids[i]!r})" if self.poi_ids is not None else ""
            raise ValueError(f"Instance.pois[{i}]{label} ({self.pois[i, 0]:.6g}, "
                             f"{self.pois[i, 1]:.6g}) cannot be served: every point within "
                             f"r = {self.radii[i]:g} of it is inside the zones")

    # ------------------------------------------------------------ travel
    def travel(self, a, b=None) -> np.ndarray:
        """Travel distances between the rows of ``a`` and ``b`` (``a`` with itself when
        None): Euclidean, or around :attr:`zones` (:func:`tourplan.zones.travel`)."""
        return zones_mod.travel(self, a, b)

    def travel_pairs(self, p, q) -> np.ndarray:
        """Travel distance from ``p[i]`` to ``q[i]`` (:func:`tourplan.zones.travel_pairs`)."""
        return zones_mod.travel_pairs(self, p, q)

    @property
    def radii(self) -> np.ndarray:
        """The ``(n,)`` sensing radius of every POI (one radius broadcast when uniform)."""
        return radii_of(self.radius, len(self.pois))

    @property
    def uniform_radius(self) -> bool:
        """True when every POI has the same radius (``radius`` is then one float)."""
        return np.ndim(self.radius) == 0

    @property
    def min_radius(self) -> float:
        """The smallest sensing radius."""
        return float(np.min(self.radius))

    @property
    def max_radius(self) -> float:
        """The largest sensing radius."""
        return float(np.max(self.radius))

    @property
    def usable_budget(self) -> float:
        """``(1 - reserve) * B``: the distance one charge may cover in the battery model."""
        return (1.0 - self.reserve) * self.budget

    # ------------------------------------------------------------------ sizes
    @property
    def n(self) -> int:
        """Number of POIs."""
        return len(self.pois)

    @property
    def k(self) -> int:
        """Number of charging stations."""
        return len(self.stations)

    # --------------------------------------------------------------- variants
    def plot(self, cover=None, ax=None, **options):
        """Draw the instance (:func:`tourplan.plot.plot_instance`, its options); returns the axes.

        :mod:`tourplan.plot` (a front end, with matplotlib) is loaded on first use.
        """
        import importlib

        return importlib.import_module("tourplan.plot").plot_instance(self, cover, ax, **options)

    def replace(self, **changes) -> Instance:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Instance):
            return NotImplemented
        return (
            np.array_equal(self.radius, other.radius)
            and self.budget == other.budget
            and self.name == other.name
            and self.reserve == other.reserve
            and self.depot_charges == other.depot_charges
            and np.array_equal(self.pois, other.pois)
            and np.array_equal(self.stations, other.stations)
            and np.array_equal(self.start, other.start)
            and self.poi_ids == other.poi_ids
            and self.crs == other.crs
            and self.zones == other.zones
        )

    __hash__ = None  # arrays are not hashable; instances compare by value

    def __repr__(self) -> str:
        label = f"{self.name!r}, " if self.name else ""
        extra = (f", reserve={self.reserve:g}" if self.reserve else "") + (
            ", depot_charges=True" if self.depot_charges else "") + (
            f", crs={self.crs!r:.40}" if self.crs else "") + (
            f", zones={len(self.zones)}" if self.zones is not None else "")
        return (
            f"Instance({label}n={self.n}, radius={radius_text(self.radius)}, k={self.k}, "
            f"budget={self.budget:g}, start=({self.start[0]:g}, {self.start[1]:g}){extra})"
        )

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        """The JSON form (``format`` ``"tourplan.instance"``); :meth:`from_dict` reads it."""
        return {
            "format": INSTANCE_FORMAT,
            "version": FORMAT_VERSION,
            "name": self.name,
            "radius": self.radius if self.uniform_radius else to_jsonable(self.radius),
            "budget": self.budget,
            "start": to_jsonable(self.start),
            "pois": to_jsonable(self.pois),
            "stations": to_jsonable(self.stations),
            "reserve": self.reserve,
            "depot_charges": self.depot_charges,
            # only when set: files of planar, unnamed instances stay as they were
            **({"poi_ids": list(self.poi_ids)} if self.poi_ids is not None else {}),
            **({"crs": self.crs} if self.crs is not None else {}),
            **({"zones": self.zones.to_json(), "zone_buffer": self.zone_buffer}
               if self.zones is not None else {}),
        }

    @classmethod
    def from_dict(cls, data, where: str = "instance") -> Instance:
        """Build an instance from its JSON form; FormatError says what is wrong and where.

        ``format`` and ``version`` may be left out (a hand-written file).
        """
        check_header(data, INSTANCE_FORMAT, where, default_format=True)
        missing = [key for key in ("pois", "radius", "budget") if key not in data]
        if missing:
            raise FormatError(f"{where}: missing field(s) {', '.join(map(repr, missing))}")
        unknown = sorted(set(data) - set(_FIELDS) - {"format", "version"})
        if unknown:
            raise FormatError(f"{where}: unknown field(s) {', '.join(map(repr, unknown))}")
        kwargs = {key: data[key] for key in _FIELDS if key in data}
        for key in ("radius", "budget", "reserve"):
            if key in kwargs and (isinstance(kwargs[key], (bool, str)) or kwargs[key] is None):
                raise FormatError(f"{where}: {key} must be a number, got {kwargs[key]!r:.60}")
        if isinstance(kwargs.get("radius"), (list, np.ndarray)) \
                and non_number_in(kwargs["radius"]) is not None:
            raise FormatError(f"{where}: radius must be a number or an array of numbers, got "
                              f"radius{non_number_in(kwargs['radius'])}")
        if "depot_charges" in kwargs and not isinstance(kwargs["depot_charges"], bool):
            raise FormatError(f"{where}: depot_charges must be true or false, "
                              f"got {kwargs['depot_charges']!r:.60}")
        for key in ("pois", "stations", "start"):
            if key in kwargs and not isinstance(kwargs[key], (list, np.ndarray)):
                raise FormatError(f"{where}: {key} must be an array, got "
                                  f"{type(kwargs[key]).__name__}")
            if key in kwargs and non_number_in(kwargs[key]) is not None:
                raise FormatError(f"{where}: {key} must hold numbers only, got "
                                  f"{key}{non_number_in(kwargs[key])}")
        if "crs" in kwargs and not (kwargs["crs"] is None or isinstance(kwargs["crs"], str)):
            raise FormatError(f"{where}: crs must be a string, got {kwargs['crs']!r:.60}")
        if "poi_ids" in kwargs and kwargs["poi_ids"] is not None:
            ids = kwargs["poi_ids"]
            if not isinstance(ids, list) or not all(isinstance(v, str) for v in ids):
                raise FormatError(f"{where}: poi_ids must be an array of strings")
        if "zones" in kwargs and kwargs["zones"] is not None and (
                not isinstance(kwargs["zones"], list) or non_number(kwargs["zones"]) is not None):
            raise FormatError(f"{where}: zones must be an array of polygons (lists of rings "
                              f"of [x, y] numbers)")
        if "zone_buffer" in kwargs and (isinstance(kwargs["zone_buffer"], (bool, str))
                                        or kwargs["zone_buffer"] is None):
            raise FormatError(f"{where}: zone_buffer must be a number, got "
                              f"{kwargs['zone_buffer']!r:.60}")
        for key in ("pois", "stations"):
            if key in kwargs and isinstance(kwargs[key], list) and kwargs[key] == []:
                kwargs[key] = np.empty((0, 2))
        try:
            return cls(**kwargs)
        except (ValueError, OverflowError) as exc:
            raise FormatError(f"{where}: {exc}") from None

    # ------------------------------------------------------------ geography
    @classmethod
    def from_lonlat(
        cls,
        pois,
        stations=None,
        start=None,
        radius: float | None = None,
        budget: float | None = None,
        crs=None,
        **options,
    ) -> Instance:
        """An instance from longitude/latitude (WGS84) points, projected to metres.

        Parameters
        ----------
        pois, stations, start
            ``(n, 2)``, ``(k, 2)`` and ``(2,)`` arrays of ``(lon, lat)`` in degrees;
            no stations by default; the start defaults to the first POI.
        radius, budget
            In metres.
        crs
            The projected (metric) CRS to project into (``"EPSG:32633"``, WKT, ...);
            default the WGS84 UTM zone of the POIs' centroid (:func:`tourplan.geo.utm_crs`).
        **options
            Further :class:`Instance` fields (``name``, ``reserve``, ``depot_charges``,
            ``poi_ids``, ``zone_buffer`` in metres); ``zones`` are given in lon/lat
            (polygons or rings) and projected like the points.

        Raises
        ------
        ValueError
            A latitude beyond +-90 (saying when longitude and latitude look
            swapped), a longitude beyond +-180, a CRS that is unknown or not
            projected, and every :class:`Instance` check.

        Examples
        --------
        >>> import tourplan as tp
        >>> inst = tp.Instance.from_lonlat([[13.40, 52.52], [13.41, 52.52]], radius=30,
        ...                                budget=5000)
        >>> inst.crs
        'EPSG:32633'
        >>> inst.to_lonlat(inst.pois[1]).round(6).tolist()
        [13.41, 52.52]
        """
        if radius is None or budget is None:
            raise ValueError("Instance.from_lonlat needs radius and budget (in metres)")
        lonlat = geo.check_lonlat(_points(pois, "Instance.from_lonlat pois"),
                                  "Instance.from_lonlat pois")
        if len(lonlat) == 0:
            raise ValueError("Instance.from_lonlat pois: no POIs")
        st = (np.empty((0, 2)) if stations is None
              else geo.check_lonlat(_points(stations, "Instance.from_lonlat stations"),
                                    "Instance.from_lonlat stations"))
        s = (lonlat[0] if start is None
             else geo.check_lonlat(_points(start, "Instance.from_lonlat start"),
                                   "Instance.from_lonlat start")[0])
        if crs is None:
            centre = lonlat.mean(axis=0)
            crs = geo.utm_crs(centre[0], centre[1])
        crs = geo.check_crs(crs, "Instance.from_lonlat crs")
        if options.get("zones") is not None:
            zones = zones_mod.as_zones(options["zones"], 0.0, "Instance.from_lonlat zones")
            if zones is not None:
                geo.check_lonlat(np.vstack([np.asarray(p.exterior.coords)
                                            for p in zones.polygons]),
                                 "Instance.from_lonlat zones")
                zones = zones.map(lambda xy: geo.project(xy, crs))
            options["zones"] = zones
        return cls(pois=geo.project(lonlat, crs), stations=geo.project(st, crs),
                   start=geo.project(s, crs), radius=radius, budget=budget, crs=crs, **options)

    def to_lonlat(self, xy) -> np.ndarray:
        """Planar points of this instance (``(2,)`` or ``(m, 2)``, metres in :attr:`crs`)
        as longitude/latitude (WGS84 degrees), same shape.

        Raises
        ------
        ValueError
            When the instance has no CRS (plain planar coordinates).
        """
        if self.crs is None:
            raise ValueError("Instance.to_lonlat: this instance has no crs (plain planar "
                             "coordinates); build it with Instance.from_lonlat or crs=...")
        pts = np.asarray(xy, dtype=float)
        if pts.shape[-1:] != (2,):
            raise ValueError(f"Instance.to_lonlat: expected points of shape (2,) or (m, 2), "
                             f"got shape {pts.shape}")
        return geo.unproject(pts, self.crs)

    # --------------------------------------------------------------- builders
    @classmethod
    def paper(
        cls,
        n: int = 200,
        budget_pct: float = 10.0,
        stations_pct: float = 7.0,
        seed: int | None = 0,
        *,
        side: float = PAPER_SIDE,
        radius: float = 1.0,
    ) -> Instance:
        """The experiment setup of the paper's section V.

        POIs uniform in the ``side x side`` square centred at the origin, start at
        the origin, ``r = radius``, ``B = budget_pct`` % of the square's diagonal,
        and ``round(stations_pct % of the area)`` stations (half rounded up)
        uniform in the square.  The defaults are the paper's n = 200,
        B = 10 %, C = 7 % (175 stations).

        Parameters
        ----------
        n
            Number of POIs (>= 1).
        budget_pct
            Budget as a percentage of the diagonal ``side * sqrt(2)``.
        stations_pct
            Number of stations as a percentage of the area ``side ** 2``.
        seed
            Seed of the ``numpy.random.default_rng`` drawing POIs, then stations.

        References
        ----------
        A. Ghosh, A. Dutta, B. Sotolongo, "Minimalist Coverage and Energy-Aware
        Tour Planning for a Mobile Robot", section V-A.
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        check_positive(budget_pct, "budget_pct")
        side = check_positive(side, "side")
        if not (np.isfinite(stations_pct) and stations_pct >= 0):
            raise ValueError(f"stations_pct must be finite and >= 0, got {stations_pct!r}")
        rng = np.random.default_rng(seed)
        half = side / 2
        pois = rng.uniform(-half, half, size=(int(n), 2))
        k = math.floor(stations_pct / 100 * side * side + 0.5)
        stations = rng.uniform(-half, half, size=(k, 2))
        budget = budget_pct / 100 * side * math.sqrt(2)
        name = f"paper n={n} B={budget_pct:g}% C={stations_pct:g}% seed={seed}"
        return cls(pois=pois, radius=radius, budget=budget, stations=stations, name=name)

    @classmethod
    def from_cetsp(cls, path, radius_factor: float = 1.0, budget: float | None = None, *,
                   name: str | None = None) -> Instance:
        """An instance from a close-enough TSP benchmark file (:mod:`tourplan.cetsp`).

        The targets are the POIs, the depot is the start, no stations; the radius
        is the file's radius x ``radius_factor`` (0.1, 0.5, 1.5: overlap ratios
        0.02, 0.1, 0.3); the budget by default one no plan reaches
        (:func:`tourplan.cetsp.unbinding_budget`).  FormatError names the file
        and line of malformed input.
        """
        from .cetsp import cetsp_fields

        return cls(**cetsp_fields(path, radius_factor, budget, name=name))
