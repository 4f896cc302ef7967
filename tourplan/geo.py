"""Geographic coordinates: longitude/latitude checks, UTM zones, projections (pyproj).

Instances are planar: their coordinates are metres in a projected (metric) CRS.
:meth:`tourplan.Instance.from_lonlat` projects longitude/latitude points with
:func:`project` to the UTM zone of their centroid (:func:`utm_crs`) or to a CRS
the caller names, and keeps that CRS on the instance (``Instance.crs``);
:func:`unproject` (``Instance.to_lonlat``) maps planar points back.

:func:`degree_like` is the one rule that refuses numbers that look like degrees
given without a CRS (all within ``[-180, 180] x [-90, 90]`` and spread over less
than the radius or the budget).  pyproj is imported on first use.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

__all__ = ["LONLAT_CRS", "utm_crs", "check_crs", "is_projected", "project", "unproject",
           "check_lonlat", "degree_like", "spread"]

LONLAT_CRS = "EPSG:4326"
"""WGS84 longitude/latitude: the CRS of ``lon,lat`` columns and of :func:`unproject`'s output."""


def utm_crs(lon: float, lat: float) -> str:
    """``"EPSG:326zz"`` (north) or ``"EPSG:327zz"`` (south): the WGS84 UTM zone holding
    ``(lon, lat)`` (standard 6-degree zones; longitude 180 is zone 60)."""
    lon, lat = float(lon), float(lat)
    zone = min(int((lon + 180.0) // 6.0) + 1, 60)
    return f"EPSG:{(32600 if lat >= 0 else 32700) + zone}"


@lru_cache(maxsize=64)
def _crs(spec: str):
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        return CRS.from_user_input(spec)
    except CRSError as exc:
        raise ValueError(f"crs {spec!r} is not a coordinate reference system pyproj knows: "
                         f"{exc}") from None


def check_crs(crs, where: str = "crs", *, projected: bool = True) -> str:
    """The canonical string of a CRS (``"EPSG:xxxx"`` where it has an EPSG code, else WKT).

    ``crs`` is anything :meth:`pyproj.crs.CRS.from_user_input` reads (``"EPSG:32633"``,
    an integer EPSG code, WKT, a ``pyproj.CRS``).  With ``projected`` a geographic CRS
    (degrees) is refused: instance coordinates are metres.
    """
    if isinstance(crs, bool) or crs is None:
        raise ValueError(f"{where} must name a coordinate reference system, got {crs!r}")
    spec = crs if isinstance(crs, str) else (f"EPSG:{crs}" if isinstance(crs, int) else None)
    if spec is None:
        try:
            spec = crs.to_wkt()
        except AttributeError:
            raise ValueError(f"{where} must be a CRS string (e.g. 'EPSG:32633'), got "
                             f"{crs!r:.60}") from None
    obj = _crs(spec)
    if projected and not obj.is_projected:
        raise ValueError(f"{where} = {spec!r:.60} is not a projected (metric) CRS; instance "
                         f"coordinates are metres: build the instance with "
                         f"Instance.from_lonlat(...) to project longitude/latitude")
    auth = obj.to_authority()
    return f"{auth[0]}:{auth[1]}" if auth else obj.to_wkt()


def is_projected(crs: str) -> bool:
    """Whether ``crs`` (a string pyproj reads) is a projected (metric) CRS."""
    return bool(_crs(crs).is_projected)


@lru_cache(maxsize=64)
def _transformer(source: str, target: str):
    from pyproj import Transformer

    return Transformer.from_crs(_crs(source), _crs(target), always_xy=True)


def _apply(points, source: str, target: str) -> np.ndarray:
    pts = np.asarray(points, dtype=float)
    flat = pts.reshape(-1, 2)
    x, y = _transformer(source, target).transform(flat[:, 0], flat[:, 1])
    out = np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])
    if not np.all(np.isfinite(out)):
        raise ValueError(f"projecting from {source} to {target:.60} gave non-finite "
                         f"coordinates (points outside the CRS's area?)")
    return out.reshape(pts.shape)


def project(lonlat, crs: str) -> np.ndarray:
    """``(..., 2)`` longitude/latitude (WGS84) -> ``x, y`` metres in ``crs``."""
    return _apply(lonlat, LONLAT_CRS, crs)


def unproject(xy, crs: str) -> np.ndarray:
    """``(..., 2)`` ``x, y`` in ``crs`` -> longitude/latitude (WGS84)."""
    return _apply(xy, crs, LONLAT_CRS)


def check_lonlat(lonlat, where: str = "points", names: tuple[str, str] = ("lon", "lat")
                 ) -> np.ndarray:
    """``lonlat`` as an ``(n, 2)`` float array of longitude, latitude; ValueError naming
    the column (``names``) for a latitude beyond +-90 (saying when longitude and
    latitude look swapped) or a longitude beyond +-180."""
    pts = np.asarray(lonlat, dtype=float).reshape(-1, 2)
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"{where}: longitude/latitude must be finite")
    if len(pts) == 0:
        return pts
    lon, lat = np.abs(pts[:, 0]), np.abs(pts[:, 1])
    if lat.max() > 90.0:
        i = int(np.argmax(lat))
        hint = (f"; column {names[0]!r} is within 90: are longitude and latitude swapped?"
                if lon.max() <= 90.0 else "")
        raise ValueError(f"{where}: column {names[1]!r} (latitude) holds "
                         f"{float(pts[i, 1])!r} (row {i + 1}), beyond +-90{hint}")
    if lon.max() > 180.0:
        i = int(np.argmax(lon))
        raise ValueError(f"{where}: column {names[0]!r} (longitude) holds "
                         f"{float(pts[i, 0])!r} (row {i + 1}), beyond +-180")
    return pts


def spread(*point_sets) -> float:
    """The larger side of the bounding box of all the points (0 for fewer than two)."""
    pts = np.concatenate([np.asarray(p, dtype=float).reshape(-1, 2) for p in point_sets])
    if len(pts) < 2:
        return 0.0
    return float((pts.max(axis=0) - pts.min(axis=0)).max())


DEGREE_MARGIN = 10.0
"""A field is degree-like when its spread is below ``min(radius, budget) / DEGREE_MARGIN``."""

DEGREE_MIN_POINTS = 3
"""...and it has at least this many distinct POIs and stations (fewer give no evidence)."""


def _distinct_at_least(points: np.ndarray, k: int) -> bool:
    """Whether ``points`` holds at least ``k`` distinct rows: O(k n), where ``np.unique``
    sorts (1.2 s of every load of a 10^6-POI plan)."""
    rest = points
    for _ in range(k):
        if not len(rest):
            return False
        rest = rest[np.any(rest != rest[0], axis=1)]
    return True


def degree_like(pois, stations, start, radius: float, budget: float) -> str | None:
    """Why these numbers look like longitude/latitude degrees, or None.

    They do when every coordinate (POIs, stations, start) is within
    ``[-180, 180] x [-90, 90]`` and the spread (:func:`spread`) of at least
    :data:`DEGREE_MIN_POINTS` distinct POIs and stations is smaller than the
    radius and the budget, by the margin :data:`DEGREE_MARGIN`: a whole field
    that fits well inside one sensing disk is the sign of degrees read as metres
    (a degree is ~111 km, so a field of degrees with a radius in metres has a
    spread of about 1e-5 of its width in radii).

    Narrower than the issue's wording (spread smaller than the radius or the
    budget) on purpose: "smaller than the budget" refuses 65 legitimate tests'
    toy fields that fit in one charge, and "smaller than the radius" with one or
    two points or without the margin refuses random tiny planar instances of the
    property tests now and then (two points within ``r`` of each other).
    """
    pts = np.concatenate([np.asarray(p, dtype=float).reshape(-1, 2)
                          for p in (pois, stations, start)])
    if not (np.all(np.abs(pts[:, 0]) <= 180.0) and np.all(np.abs(pts[:, 1]) <= 90.0)):
        return None
    field = np.concatenate([np.asarray(p, dtype=float).reshape(-1, 2) for p in (pois, stations)])
    if not _distinct_at_least(field, DEGREE_MIN_POINTS):
        return None
    s = spread(field)
    limit = min(radius, budget) / DEGREE_MARGIN
    if s < limit:
        than = f"the radius {radius:g}" if radius <= budget else f"the budget {budget:g}"
        return (f"the coordinates look like longitude/latitude degrees (all within "
                f"[-180, 180] x [-90, 90], spread {s:.3g} far smaller than {than}): give "
                f"them with Instance.from_lonlat(...) (CLI: a lon,lat header or --crs "
                f"EPSG:4326), or name the projected CRS they are in (crs=..., CLI --crs)")
    return None
