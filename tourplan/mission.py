"""Mission files: a plan's route written for GIS tools and ground stations (issue 17, item 5).

:func:`export` writes a plan in one of :data:`FORMATS` (a registry by name):

``csv``
    The route's waypoints, ``seq,kind,index,x,y,travelled,charge`` in the
    instance's planar coordinates (:func:`tourplan.io.export_route`).
``geojson``
    For an instance with a CRS: RFC 7946 GeoJSON in WGS84 (``[lon, lat]``):
    the POIs (with their ids), the service locations, the stations, the start,
    and one LineString per flight (:meth:`tourplan.plan.Plan.flights`) with its
    index, length, energy and charge left (and, under the time model, its
    ``start_time``, ``end_time``, ``duration``, ``travel_time``,
    ``service_time`` and ``charge_time`` in seconds, and the mission's
    ``duration``).  For a planar instance: the route
    in planar ``x, y`` as before (read back by :func:`tourplan.load`).
``kml``
    OGC KML 2.2: a Document with one LineString Placemark per flight
    (``lon,lat,alt``) and a Point Placemark per POI, service location,
    station and the start.
``qgc``
    A QGroundControl ``.plan`` (JSON): the start as the planned home
    position and one ``MAV_CMD_NAV_WAYPOINT`` (16) item per waypoint after it,
    at ``altitude`` metres above home (frame 3, ``MAV_FRAME_GLOBAL_RELATIVE_ALT``).
``wpl``
    The MAVLink plain-text mission ``QGC WPL 110``: tab-separated lines
    ``index, current, frame, command, p1..p4, lat, lon, alt, autocontinue``,
    item 0 the home position.

``qgc`` and ``wpl`` write one mission with every waypoint of the route (the
stops at charging stations are waypoints of it), or with ``per_flight=True``
one file per flight, ``<stem>_flight<k><suffix>`` (k from 1), whose home is
where the flight takes off.  ``geojson`` (with a CRS), ``kml``, ``qgc`` and
``wpl`` need longitude and latitude: an instance without a CRS is refused.
"""

from __future__ import annotations

import json
import os
import sys
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .route import Route
from .serial import json_chunks

__all__ = ["FORMATS", "MissionFormat", "export", "mission_text"]

MAV_CMD_NAV_WAYPOINT = 16
MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_QUADROTOR = 2
KML_NS = "http://www.opengis.net/kml/2.2"
DEFAULT_SPEED = 5.0
"""Cruise and hover speed (m/s) of a mission file whose plan has no model speed."""


@dataclass(frozen=True)
class MissionFormat:
    """One export format: ``write(plan, route, **options) -> str``, the file suffix, whether it
    needs longitude/latitude (an instance with a CRS) and whether it can be split by flight."""

    name: str
    write: Callable[..., str]
    suffix: str
    lonlat: bool
    per_flight: bool = False
    help: str = ""


def _lonlat(plan, points, fmt: str) -> np.ndarray:
    inst = plan.instance
    if inst.crs is None:
        raise ValueError(f"export format {fmt!r} needs longitude/latitude, and this instance "
                         f"has no CRS (plain planar coordinates); build it with "
                         f"Instance.from_lonlat or --crs, or use format 'csv' or 'geojson'")
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    return inst.to_lonlat(pts) if len(pts) else pts


def _speed(plan, speed: float | None) -> float:
    """The speed of a mission file: the one given, else the plan's model's (the time model),
    else 5 m/s."""
    if speed is not None:
        return speed
    return float(getattr(plan.model, "speed", DEFAULT_SPEED))


def _times(f) -> dict:
    """A flight's times for a file (none under a model without time)."""
    if f.start_time is None:
        return {}
    return {"start_time": f.start_time, "end_time": f.end_time, "duration": f.duration,
            "travel_time": f.travel_time, "service_time": f.service_time,
            "charge_time": f.charge_time}


def _check_options(altitude: float, speed: float) -> None:
    for name, v in (("altitude", altitude), ("speed", speed)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise ValueError(f"export: {name} must be a finite number, got {v!r}")
    if speed <= 0:
        raise ValueError(f"export: speed must be > 0, got {speed!r}")


# --------------------------------------------------------------------------- csv
def _csv(plan, route: Route | None = None, **_):
    from .io import route_chunks

    return route_chunks(plan, "csv")  # streamed: batches of rows


# --------------------------------------------------------------------------- geojson
def _point(lon, lat, **props) -> dict:
    return {"type": "Feature", "geometry": {"type": "Point", "coordinates": [lon, lat]},
            "properties": props}


def _geojson(plan, route: Route | None = None, **_):
    inst = plan.instance
    if inst.crs is None:
        from .io import route_chunks

        return route_chunks(plan, "geojson")
    # every projection now (errors before a byte is written), the features one by one
    pois = _lonlat(plan, inst.pois, "geojson").tolist()
    locations = _lonlat(plan, plan.locations, "geojson").tolist()
    stations = _lonlat(plan, inst.stations, "geojson").tolist()
    start = _lonlat(plan, inst.start, "geojson")[0].tolist()
    flights = [(f, _lonlat(plan, f.waypoints.points, "geojson").tolist())
               for f in plan.flights()]

    def features():
        for i, (lon, lat) in enumerate(pois):
            props = {"what": "poi", "index": i, "radius": float(inst.radii[i])}
            if inst.poi_ids is not None:
                props["id"] = inst.poi_ids[i]
            yield _point(lon, lat, **props)
        for j, (lon, lat) in enumerate(locations):
            yield _point(lon, lat, what="service", index=j)
        for k, (lon, lat) in enumerate(stations):
            yield _point(lon, lat, what="station", index=k)
        yield _point(*start, what="start", charges=bool(inst.depot_charges))
        for k, (f, coords) in enumerate(flights, start=1):
            yield {"type": "Feature",
                   "geometry": {"type": "LineString", "coordinates": coords},
                   "properties": {"what": "flight", "flight": k, "length": f.length,
                                  "energy": f.energy, "charge_left": f.charge_left,
                                  "from": f.from_kind.value, "to": f.to_kind.value,
                                  "services": f.services.tolist(), **_times(f)}}

    head = {"type": "FeatureCollection", "name": inst.name, "source_crs": inst.crs,
            "length": plan.length}
    if plan.duration is not None:
        head["duration"] = plan.duration
    return json_chunks(head, "features", features())


# --------------------------------------------------------------------------- kml
def _kml(plan, route: Route | None = None, *, altitude: float = 30.0,
         speed: float | None = None, **_) -> str:
    speed = _speed(plan, speed)
    _check_options(altitude, speed)
    inst = plan.instance
    ET.register_namespace("", KML_NS)

    def sub(parent, tag, text=None):
        e = ET.SubElement(parent, f"{{{KML_NS}}}{tag}")
        if text is not None:
            e.text = text
        return e

    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = sub(root, "Document")
    sub(doc, "name", inst.name or "tourplan mission")

    def placemark(name, lonlat, alt, line=False, description=None):
        pm = sub(doc, "Placemark")
        sub(pm, "name", name)
        if description:
            sub(pm, "description", description)
        geom = sub(pm, "LineString" if line else "Point")
        if line:
            sub(geom, "altitudeMode", "relativeToGround")
        sub(geom, "coordinates", " ".join(f"{lo!r},{la!r},{alt!r}" for lo, la in lonlat))

    for k, f in enumerate(plan.flights(), start=1):
        placemark(f"flight {k}", _lonlat(plan, f.waypoints.points, "kml").tolist(),
                  float(altitude), line=True,
                  description=f"length {f.length:.1f} m, charge left {f.charge_left:.1f}"
                  + ("" if f.start_time is None else
                     f", {f.start_time:.1f} s to {f.end_time:.1f} s, then charging "
                     f"{f.charge_time:.1f} s"))
    ids = inst.poi_ids
    for i, p in enumerate(_lonlat(plan, inst.pois, "kml").tolist()):
        placemark(f"POI {ids[i] if ids is not None else i}", [p], 0.0)
    for j, p in enumerate(_lonlat(plan, plan.locations, "kml").tolist()):
        placemark(f"service {j}", [p], float(altitude))
    for k, p in enumerate(_lonlat(plan, inst.stations, "kml").tolist()):
        placemark(f"station {k}", [p], 0.0)
    placemark("start", _lonlat(plan, inst.start, "kml").tolist(), 0.0)
    ET.indent(root)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            + ET.tostring(root, encoding="unicode") + "\n")


# --------------------------------------------------------------------------- qgc / wpl
def _qgc(plan, route: Route | None = None, *, altitude: float = 30.0,
         speed: float | None = None, firmware_type: int = MAV_AUTOPILOT_PX4,
         vehicle_type: int = MAV_TYPE_QUADROTOR, **_) -> str:
    speed = _speed(plan, speed)
    _check_options(altitude, speed)
    route = plan.route if route is None else route
    ll = _lonlat(plan, route.points, "qgc")
    home_lon, home_lat = ll[0].tolist()
    alt = float(altitude)
    items = [{"type": "SimpleItem", "command": MAV_CMD_NAV_WAYPOINT,
              "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT, "params": [0, 0, 0, None, lat, lon, alt],
              "autoContinue": True, "doJumpId": k, "AMSLAltAboveTerrain": None,
              "Altitude": alt, "AltitudeMode": 1}
             for k, (lon, lat) in enumerate(ll[1:].tolist(), start=1)]
    data = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "mission": {"version": 2, "firmwareType": int(firmware_type),
                        "vehicleType": int(vehicle_type), "cruiseSpeed": float(speed),
                        "hoverSpeed": float(speed), "globalPlanAltitudeMode": 1,
                        "plannedHomePosition": [home_lat, home_lon, 0.0], "items": items},
            "geoFence": {"circles": [], "polygons": [], "version": 2},
            "rallyPoints": {"points": [], "version": 2}}
    return json.dumps(data, indent=1, allow_nan=False) + "\n"


def _wpl(plan, route: Route | None = None, *, altitude: float = 30.0,
         speed: float | None = None, **_) -> str:
    speed = _speed(plan, speed)
    _check_options(altitude, speed)
    route = plan.route if route is None else route
    ll = _lonlat(plan, route.points, "wpl")
    lines = ["QGC WPL 110"]
    for k, (lon, lat) in enumerate(ll.tolist()):
        home = k == 0
        fields = [k, int(home), MAV_FRAME_GLOBAL if home else MAV_FRAME_GLOBAL_RELATIVE_ALT,
                  MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, repr(lat), repr(lon),
                  0.0 if home else float(altitude), 1]
        lines.append("\t".join(map(str, fields)))
    return "\n".join(lines) + "\n"


FORMATS: dict[str, MissionFormat] = {f.name: f for f in (
    MissionFormat("csv", _csv, ".csv", lonlat=False,
                  help="the route's waypoints, planar x, y"),
    MissionFormat("geojson", _geojson, ".geojson", lonlat=False,
                  help="WGS84 POIs, locations, stations, one LineString per flight "
                       "(planar route without a CRS)"),
    MissionFormat("kml", _kml, ".kml", lonlat=True, help="OGC KML, flights and points"),
    MissionFormat("qgc", _qgc, ".plan", lonlat=True, per_flight=True,
                  help="QGroundControl .plan mission"),
    MissionFormat("wpl", _wpl, ".waypoints", lonlat=True, per_flight=True,
                  help="MAVLink plain waypoint file, QGC WPL 110"),
)}
"""The export formats by name (:class:`MissionFormat`)."""

_ALIASES = {"json": "geojson", "plan": "qgc", "waypoints": "wpl", "txt": "wpl"}


def format_of(path: str | os.PathLike | None, format: str | None = None) -> str:
    """The format named, or the one ``path``'s suffix implies; ValueError listing the formats."""
    name = format
    if name is None and path is not None and str(path) != "-":
        name = Path(path).suffix.lstrip(".").lower()
        name = _ALIASES.get(name, name)
    if name not in FORMATS:
        how = "given" if format is not None else f"from the path {str(path)!r}"
        raise ValueError(f"export format {name!r} ({how}) unknown; valid: {', '.join(FORMATS)}")
    return name


def mission_text(plan, format: str, route: Route | None = None, **options) -> str:
    """The text of ``plan`` (or of its sub-route ``route``) in ``format``."""
    chunks = mission_chunks(plan, format, route, **options)
    return chunks if isinstance(chunks, str) else "".join(chunks)


def mission_chunks(plan, format: str, route: Route | None = None, **options):
    """:func:`mission_text` as a string or an iterator of pieces (CSV and GeoJSON are
    streamed: rows in batches, features one by one)."""
    fmt = FORMATS[format_of(None, format)]
    if fmt.lonlat:
        _lonlat(plan, np.empty((0, 2)), fmt.name)
    return fmt.write(plan, route, **options)


def export(plan, path: str | os.PathLike, format: str | None = None, *,
           per_flight: bool = False, altitude: float = 30.0, speed: float | None = None,
           **options) -> list[Path]:
    """Write ``plan`` as a mission file.

    Parameters
    ----------
    plan
        A :class:`~tourplan.plan.Plan`.
    path
        File to write; ``"-"`` writes to standard output.
    format
        One of :data:`FORMATS` (``csv``, ``geojson``, ``kml``, ``qgc``, ``wpl``);
        by default the one ``path``'s suffix names (``.plan`` is ``qgc``,
        ``.waypoints`` ``wpl``).
    per_flight
        ``qgc`` and ``wpl`` only: one file per flight, ``<stem>_flight<k><suffix>``.
    altitude, speed
        Flight altitude above home (metres) and cruise/hover speed (m/s) of the
        ``qgc``, ``wpl`` and ``kml`` files; the speed defaults to the plan's
        model's (``TimeModel.speed``), else :data:`DEFAULT_SPEED`.
    **options
        Further format options (``qgc``: ``firmware_type``, ``vehicle_type``).

    Returns
    -------
    list of Path
        The files written (empty for standard output).

    Raises
    ------
    ValueError
        For an unknown format, or a lon/lat format on an instance without a CRS.
    """
    name = format_of(path, format)
    fmt = FORMATS[name]
    opts = dict(altitude=altitude, speed=speed, **options)
    if per_flight:
        if not fmt.per_flight:
            raise ValueError(f"export: per_flight applies to the formats "
                             f"{', '.join(f.name for f in FORMATS.values() if f.per_flight)}, "
                             f"not {name!r}")
        if str(path) == "-":
            raise ValueError("export: per_flight writes one file per flight; give a path, "
                             "not '-'")
        mission_text(plan, name, **opts)  # refuse a planar instance before anything is written
        base = Path(path)
        suffix = base.suffix or fmt.suffix
        out = []
        for k, f in enumerate(plan.flights(), start=1):
            p = base.with_name(f"{base.stem}_flight{k}{suffix}")
            with p.open("w", newline="") as fh:
                fh.write(mission_text(plan, name, route=f.waypoints, **opts))
            out.append(p)
        return out
    chunks = mission_chunks(plan, name, **opts)
    if isinstance(chunks, str):
        chunks = [chunks]
    if str(path) == "-":
        sys.stdout.writelines(chunks)
        sys.stdout.flush()
        return []
    p = Path(path)
    with p.open("w", newline="") as fh:
        fh.writelines(chunks)
    return [p]

