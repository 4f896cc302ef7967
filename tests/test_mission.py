"""Mission files (issue 17, item 5): tp.export and `tourplan export --format` with GeoJSON in
WGS84, KML, QGroundControl .plan, QGC WPL 110 and CSV; `--out -` to standard output."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import geojson
import numpy as np
import pytest

import tourplan as tp
from tourplan.cli import main
from tourplan.mission import FORMATS, KML_NS, MAV_CMD_NAV_WAYPOINT

# a few hundred metres of Tempelhofer Feld, Berlin (lon, lat)
POIS = np.array([[13.3976, 52.4772], [13.4009, 52.4747], [13.4031, 52.4712],
                 [13.3990, 52.4700], [13.3955, 52.4765], [13.4050, 52.4760],
                 [13.4020, 52.4790], [13.3960, 52.4730]])
STATIONS = np.array([[13.3968, 52.4724], [13.4044, 52.4735]])
START = np.array([13.4015, 52.4782])


@pytest.fixture(scope="module")
def geo_plan():
    inst = tp.Instance.from_lonlat(POIS, STATIONS, START, radius=60, budget=900,
                                   poi_ids=[f"P{i}" for i in range(len(POIS))],
                                   depot_charges=True)
    return tp.plan(inst, model="battery", preset="paper")


@pytest.fixture(scope="module")
def planar_plan():
    return tp.plan(tp.Instance.paper(n=30, budget_pct=30, stations_pct=10, seed=1), preset="paper")


def text(plan, fmt, tmp_path, **kw) -> str:
    (p,) = tp.export(plan, tmp_path / f"m{FORMATS[fmt].suffix}", format=fmt, **kw)
    return p.read_text()


def test_the_plan_has_several_flights(geo_plan):
    assert len(geo_plan.flights()) >= 2  # so that the per-flight parts are exercised


def test_geojson_is_valid_wgs84_in_lon_lat_order(geo_plan, tmp_path):
    inst = geo_plan.instance
    s = text(geo_plan, "geojson", tmp_path)
    assert geojson.loads(s).is_valid
    feats = json.loads(s)["features"]
    by = {}
    for f in feats:
        by.setdefault(f["properties"]["what"], []).append(f)
    pois = np.array([f["geometry"]["coordinates"] for f in by["poi"]])
    assert np.allclose(pois, POIS, atol=1e-9)  # lon first, lat second
    assert np.allclose(pois, inst.to_lonlat(inst.pois), atol=1e-12)
    assert [f["properties"]["id"] for f in by["poi"]] == list(inst.poi_ids)
    assert np.allclose([f["geometry"]["coordinates"] for f in by["station"]], STATIONS)
    assert np.allclose(by["start"][0]["geometry"]["coordinates"], START)
    assert np.allclose([f["geometry"]["coordinates"] for f in by["service"]],
                       inst.to_lonlat(geo_plan.locations))
    flights = geo_plan.flights()
    assert len(by["flight"]) == len(flights)
    for k, (f, fl) in enumerate(zip(by["flight"], flights, strict=True), start=1):
        assert f["geometry"]["type"] == "LineString"
        assert f["properties"]["flight"] == k
        assert f["properties"]["length"] == pytest.approx(fl.length)
        assert f["properties"]["charge_left"] == pytest.approx(fl.charge_left)
        assert np.allclose(f["geometry"]["coordinates"], inst.to_lonlat(fl.waypoints.points))


def test_planar_geojson_and_csv_unchanged(planar_plan, tmp_path):
    from tourplan.io import export_route

    for fmt in ("geojson", "csv"):
        old = export_route(planar_plan, tmp_path / f"old.{fmt}", fmt).read_bytes()
        (new,) = tp.export(planar_plan, tmp_path / f"new.{fmt}")
        assert new.read_bytes() == old
    assert isinstance(tp.load(tmp_path / "new.geojson"), tp.Route)


def test_qgc_plan_structure(geo_plan, tmp_path):
    inst = geo_plan.instance
    d = json.loads(text(geo_plan, "qgc", tmp_path, altitude=40.0, speed=7.0))
    assert (d["fileType"], d["version"], d["groundStation"]) == ("Plan", 1, "QGroundControl")
    assert d["geoFence"]["version"] == 2 and d["rallyPoints"]["version"] == 2
    m = d["mission"]
    assert m["version"] == 2 and m["cruiseSpeed"] == 7.0 and m["hoverSpeed"] == 7.0
    assert np.allclose(m["plannedHomePosition"][:2], START[::-1])  # lat, lon
    items = m["items"]
    assert len(items) == len(geo_plan.route) - 1
    ll = inst.to_lonlat(geo_plan.route.points[1:])
    for k, it in enumerate(items):
        assert it["type"] == "SimpleItem" and it["command"] == MAV_CMD_NAV_WAYPOINT
        assert it["doJumpId"] == k + 1 and it["autoContinue"] is True
        assert it["frame"] == 3 and it["Altitude"] == 40.0 and len(it["params"]) == 7
        assert np.allclose(it["params"][4:6], ll[k, ::-1]) and it["params"][6] == 40.0


def test_qgc_one_mission_per_flight(geo_plan, tmp_path):
    paths = tp.export(geo_plan, tmp_path / "m.plan", per_flight=True)
    flights = geo_plan.flights()
    assert [p.name for p in paths] == [f"m_flight{k}.plan" for k in range(1, len(flights) + 1)]
    for p, f in zip(paths, flights, strict=True):
        m = json.loads(p.read_text())["mission"]
        home = geo_plan.instance.to_lonlat(f.waypoints.points[0])
        assert np.allclose(m["plannedHomePosition"][:2], home[::-1])
        assert len(m["items"]) == len(f.waypoints) - 1
    assert not (tmp_path / "m.plan").exists()


def test_wpl_lines(geo_plan, tmp_path):
    lines = text(geo_plan, "wpl", tmp_path, altitude=25.0).splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [ln.split("\t") for ln in lines[1:]]
    assert len(rows) == len(geo_plan.route) and all(len(r) == 12 for r in rows)
    ll = geo_plan.instance.to_lonlat(geo_plan.route.points)
    for k, r in enumerate(rows):
        assert int(r[0]) == k and int(r[1]) == (k == 0) and int(r[3]) == MAV_CMD_NAV_WAYPOINT
        assert np.allclose([float(r[8]), float(r[9])], ll[k, ::-1])
        assert float(r[10]) == (0.0 if k == 0 else 25.0) and r[11] == "1"


def test_kml_parses_with_the_kml_namespace(geo_plan, tmp_path):
    root = ET.fromstring(text(geo_plan, "kml", tmp_path))
    assert root.tag == f"{{{KML_NS}}}kml"
    ns = {"k": KML_NS}
    lines = root.findall("k:Document/k:Placemark/k:LineString/k:coordinates", ns)
    assert len(lines) == len(geo_plan.flights())
    first = np.array([[float(v) for v in c.split(",")] for c in lines[0].text.split()])
    assert np.allclose(first[0, :2], START) and np.all(first[:, 2] == 30.0)
    points = root.findall("k:Document/k:Placemark/k:Point", ns)
    inst = geo_plan.instance
    assert len(points) == len(inst.pois) + len(geo_plan.locations) + len(inst.stations) + 1


@pytest.mark.parametrize("fmt", ["kml", "qgc", "wpl"])
def test_planar_instance_refused_for_lonlat_formats(planar_plan, tmp_path, fmt):
    with pytest.raises(ValueError, match=rf"'{fmt}'.*has no CRS"):
        tp.export(planar_plan, tmp_path / "x", format=fmt)
    assert not (tmp_path / "x").exists()


def test_unknown_format_and_bad_options(geo_plan, tmp_path):
    with pytest.raises(ValueError, match="'gpx'.*valid: csv, geojson, kml, qgc, wpl"):
        tp.export(geo_plan, tmp_path / "x.gpx")
    with pytest.raises(ValueError, match="speed must be > 0"):
        tp.export(geo_plan, tmp_path / "x.plan", speed=0)
    with pytest.raises(ValueError, match="per_flight applies to the formats qgc, wpl"):
        tp.export(geo_plan, tmp_path / "x.kml", per_flight=True)


@pytest.fixture()
def plan_files(geo_plan, planar_plan, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    tp.save(geo_plan, "geo.json")
    tp.save(planar_plan, "flat.json")


def test_cli_formats_and_stdout(plan_files, geo_plan, capsys):
    for fmt in FORMATS:
        out = f"m{FORMATS[fmt].suffix}"
        assert main(["export", "geo.json", "--out", out]) == 0  # format from the suffix
        capsys.readouterr()
        assert main(["export", "geo.json", "--format", fmt, "--out", "-"]) == 0
        assert capsys.readouterr().out == Path(out).read_bytes().decode(), fmt
    assert main(["export", "geo.json", "--format", "wpl", "--out", "w.txt", "--per-flight",
                 "--altitude", "12"]) == 0
    assert Path("w_flight1.txt").read_text().splitlines()[2].split("\t")[10] == "12.0"
    assert len(list(Path().glob("w_flight*.txt"))) == len(geo_plan.flights())


def test_cli_refuses_planar_for_qgc(plan_files, capsys):
    assert main(["export", "flat.json", "--format", "qgc", "--out", "x.plan"]) == 1
    err = capsys.readouterr().err
    assert "'qgc'" in err and "no CRS" in err and not Path("x.plan").exists()


def test_southern_western_site_and_ids_needing_escapes(tmp_path):
    # Quito (west, south of the equator): signs and order of lon, lat; ids with XML specials
    lonlat = np.array([[-78.470, -0.180], [-78.468, -0.182], [-78.472, -0.179]])
    ids = ["a&b", "<c>", 'd"e']
    inst = tp.Instance.from_lonlat(lonlat, radius=50, budget=5000, poi_ids=ids)
    p = tp.plan(inst, preset="paper")
    d = json.loads(text(p, "qgc", tmp_path))
    lat, lon = d["mission"]["plannedHomePosition"][:2]
    assert (lat, lon) == pytest.approx((-0.180, -78.470))
    gj = json.loads(text(p, "geojson", tmp_path))
    pois = [f for f in gj["features"] if f["properties"]["what"] == "poi"]
    assert np.allclose([f["geometry"]["coordinates"] for f in pois], lonlat)
    root = ET.fromstring(text(p, "kml", tmp_path))
    names = [e.text for e in root.iter(f"{{{KML_NS}}}name")]
    assert {f"POI {i}" for i in ids} <= set(names)
