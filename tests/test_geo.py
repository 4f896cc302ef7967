"""Geographic instances (issue 17, items 1 and 2): CSV columns by header name, ids kept,
longitude/latitude projected to a metric CRS (pyproj), degrees without a CRS refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from tourplan import geo
from tourplan.cli import main
from tourplan.errors import FormatError
from tourplan.io import read_points_csv, read_points_table

# `tourplan plan` as it ran before presets: the paper's pipeline
PAPER_PLAN = ["plan", "--preset", "paper"]

# (lon, lat) fields of a few hundred metres: Berlin, Sydney (south), both sides of the UTM
# zone boundary at 12 E, near the antimeridian, Quito (the equator), Tromso (north)
PLACES = {
    "berlin": (13.40, 52.52),
    "sydney": (151.21, -33.87),
    "zone-west": (11.999, 47.80),
    "zone-east": (12.001, 47.80),
    "antimeridian": (179.99, -16.5),
    "quito": (-78.47, -0.18),
    "tromso": (18.95, 69.65),
}


def field(lon: float, lat: float, n: int = 12, seed: int = 0) -> np.ndarray:
    """``n`` (lon, lat) points within about 500 m of ``(lon, lat)``."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(-0.004, 0.004, size=(n, 2))
    return np.column_stack([np.clip(lon + d[:, 0], -180, 180), lat + d[:, 1]])


# --------------------------------------------------------------------------- projection
@pytest.mark.parametrize("place", sorted(PLACES))
def test_projection_round_trip_within_a_millimetre(place):
    lonlat = field(*PLACES[place])
    inst = tp.Instance.from_lonlat(lonlat, lonlat[:2] + 0.0005, radius=25, budget=4000)
    back = inst.to_lonlat(inst.pois)
    # a millimetre is about 9e-9 degrees of latitude; measure it in metres instead
    again = geo.project(back, inst.crs)
    assert np.max(np.hypot(*(again - inst.pois).T)) < 1e-3
    assert np.max(np.abs(back - lonlat)) < 1e-8
    assert np.max(np.abs(inst.to_lonlat(inst.stations) - (lonlat[:2] + 0.0005))) < 1e-8
    # the start defaults to the first POI
    assert np.allclose(inst.to_lonlat(inst.start), lonlat[0], atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(lon=st.floats(-179.9, 179.9), lat=st.floats(-79.9, 83.9))
def test_round_trip_anywhere_utm_covers(lon, lat):
    inst = tp.Instance.from_lonlat(field(lon, lat, n=3), radius=10, budget=1000)
    assert np.max(np.abs(geo.project(inst.to_lonlat(inst.pois), inst.crs) - inst.pois)) < 1e-3


def test_utm_zone_is_the_centroids():
    assert geo.utm_crs(13.4, 52.5) == "EPSG:32633"
    assert geo.utm_crs(11.999, 47.8) == "EPSG:32632"
    assert geo.utm_crs(12.001, 47.8) == "EPSG:32633"
    assert geo.utm_crs(151.2, -33.9) == "EPSG:32756"
    assert geo.utm_crs(180.0, 0.0) == "EPSG:32660"
    assert tp.Instance.from_lonlat(field(*PLACES["sydney"]), radius=5, budget=900).crs \
        == "EPSG:32756"


def test_a_named_crs_is_used_and_a_geographic_one_refused():
    inst = tp.Instance.from_lonlat(field(*PLACES["berlin"]), radius=5, budget=900,
                                   crs="EPSG:25833")
    assert inst.crs == "EPSG:25833"
    with pytest.raises(ValueError, match="not a projected"):
        tp.Instance.from_lonlat(field(*PLACES["berlin"]), radius=5, budget=900,
                                crs="EPSG:4326")
    with pytest.raises(ValueError, match="not a coordinate reference system"):
        tp.Instance.from_lonlat(field(*PLACES["berlin"]), radius=5, budget=900, crs="EPSG:0")


def test_latitude_beyond_90_and_swapped_columns_are_named():
    with pytest.raises(ValueError, match=r"'lat'.*beyond \+-90.*swapped"):
        tp.Instance.from_lonlat([[52.52, 113.4], [52.53, 113.41]], radius=5, budget=900)
    with pytest.raises(ValueError, match=r"'lat'.*beyond \+-90") as info:
        tp.Instance.from_lonlat([[152.52, 113.4]], radius=5, budget=900)
    assert "are longitude and latitude swapped" not in str(info.value)
    with pytest.raises(ValueError, match=r"'lon'.*beyond \+-180"):
        tp.Instance.from_lonlat([[190.0, 10.0]], radius=5, budget=900)


def test_to_lonlat_needs_a_crs():
    with pytest.raises(ValueError, match="no crs"):
        tp.Instance(pois=[[0, 0], [30, 0]], radius=1, budget=100).to_lonlat([0, 0])


# --------------------------------------------------------------------------- degree check
def test_degrees_without_a_crs_are_refused():
    lonlat = field(*PLACES["berlin"])
    with pytest.raises(ValueError, match="look like longitude/latitude degrees"):
        tp.Instance(pois=lonlat, radius=30, budget=3000)
    with pytest.raises(ValueError, match="look like longitude/latitude degrees"):
        tp.Instance(pois=lonlat, radius=30, budget=3000, start=lonlat[0])
    # the same numbers named as metres of a projected CRS are taken as they are
    assert tp.Instance(pois=lonlat, radius=30, budget=3000, crs="EPSG:32633").n == len(lonlat)


def test_small_planar_instances_are_not_degree_like():
    # spread larger than the radius: a planar toy field, even inside the degree box
    assert tp.Instance(pois=[[0, 0], [10, 10]], radius=1, budget=50).n == 2
    # a single point (no spread to judge by) and coordinates outside the box
    assert tp.Instance(pois=[[1, 2]], radius=5, budget=50).n == 1
    assert tp.Instance(pois=[[500, 2], [500.5, 2]], radius=5, budget=50).n == 2
    # two points within r, or three within r but not within r / 10: planar toy fields
    assert tp.Instance(pois=[[1, 2], [1.2, 2]], radius=5, budget=50).n == 2
    assert tp.Instance(pois=[[1, 2], [1.2, 2], [1, 5]], radius=5, budget=50).n == 3
    none = np.empty((0, 2))
    assert geo.degree_like([[0, 0], [0.05, 0], [0, 0.05]], none, [0, 0], 1.0, 10.0)
    assert geo.degree_like([[0, 0], [0.05, 0]], [[0, 0.05]], [9, 9], 1.0, 10.0)
    assert geo.degree_like([[0, 0], [0.05, 0]], none, [0, 0], 1.0, 10.0) is None
    assert geo.degree_like([[0, 0], [0.5, 0], [0, 0.5]], none, [0, 0], 1.0, 10.0) is None


# --------------------------------------------------------------------------- save / load
def test_crs_and_ids_survive_save_and_load(tmp_path):
    lonlat = field(*PLACES["sydney"], n=4)
    inst = tp.Instance.from_lonlat(lonlat, radius=20, budget=3000, name="bondi",
                                   poi_ids=("a", "b", "c", "d"))
    path = tp.save(inst, tmp_path / "inst.json")
    data = json.loads(path.read_text())
    assert data["crs"] == "EPSG:32756" and data["poi_ids"] == ["a", "b", "c", "d"]
    back = tp.load(path)
    assert back == inst and back.crs == inst.crs and back.poi_ids == inst.poi_ids
    assert np.allclose(back.to_lonlat(back.pois), lonlat, atol=1e-9)


def test_old_files_without_the_new_fields_load_and_planar_files_do_not_change(tmp_path):
    inst = tp.Instance(pois=[[0, 0], [10, 4]], radius=1, budget=40)
    data = inst.to_dict()
    assert "crs" not in data and "poi_ids" not in data
    loaded = tp.io.from_dict(data)
    assert loaded.crs is None and loaded.poi_ids is None


def test_bad_ids_and_crs_in_a_file_are_format_errors(tmp_path):
    base = tp.Instance(pois=[[0, 0], [10, 4]], radius=1, budget=40).to_dict()
    for change, match in [({"poi_ids": ["a"]}, "1 ids for 2 POIs"),
                          ({"poi_ids": [1, 2]}, "array of strings"),
                          ({"crs": 4326}, "crs must be a string"),
                          ({"crs": "EPSG:4326"}, "not a projected")]:
        (tmp_path / "i.json").write_text(json.dumps({**base, **change}))
        with pytest.raises(FormatError, match=match):
            tp.load(tmp_path / "i.json")


# --------------------------------------------------------------------------- plans
def test_a_plan_on_a_lonlat_instance_turns_back_into_lonlat(tmp_path):
    lonlat = field(*PLACES["berlin"], n=20, seed=3)
    stations = field(*PLACES["berlin"], n=3, seed=4)
    inst = tp.Instance.from_lonlat(lonlat, stations, radius=40, budget=2500)
    p = tp.plan(inst, preset="paper")
    assert tp.simulate(p).feasible
    route_ll = inst.to_lonlat(p.route.points)
    assert route_ll.shape == p.route.points.shape
    assert np.all(np.abs(route_ll - PLACES["berlin"]) < 0.01)  # all within the field
    # every POI is within r of a service location, measured again from lon/lat
    service = p.route.points[p.route.codes == 1]
    proj = geo.project(route_ll[p.route.codes == 1], inst.crs)
    assert np.max(np.abs(proj - service)) < 1e-3
    again = tp.load(tp.save(p, tmp_path / "plan.json"))
    assert again.instance.crs == inst.crs


# --------------------------------------------------------------------------- CSV headers
def write(tmp_path, name: str, text: str):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_header_id_first_keeps_the_ids(tmp_path):
    f = write(tmp_path, "pois.csv", "id,x,y\nA,10,20\nB,30,40\nC,50,5\n")
    t = read_points_table(f)
    assert t.points.tolist() == [[10, 20], [30, 40], [50, 5]]
    assert t.ids == ("A", "B", "C") and not t.lonlat


def test_cli_instance_with_an_id_column_reads_x_and_y(tmp_path, capsys, monkeypatch):
    """Before issue 17 this exited 0 reading the id column as x ("3 POIs in [1, 3] x ...")."""
    monkeypatch.chdir(tmp_path)
    write(tmp_path, "pois.csv", "id,x,y\n1,10,20\n2,30,40\n3,50,5\n")
    assert main(["instance", "pois.csv", "--radius", "5", "--budget", "100",
                 "--out", "inst.json"]) == 0
    assert "3 POIs in [10, 50] x [5, 40]" in capsys.readouterr().out
    inst = tp.load(tmp_path / "inst.json")
    assert inst.pois.tolist() == [[10, 20], [30, 40], [50, 5]]
    assert inst.poi_ids == ("1", "2", "3")


@pytest.mark.parametrize("header,row", [("lon,lat", "{lon},{lat}"),
                                        ("LAT,LON", "{lat},{lon}"),
                                        ("Latitude,Longitude", "{lat},{lon}"),
                                        ("name,alt,lat,note,lon", "p,30,{lat},x,{lon}")])
def test_lon_lat_headers_in_any_order(tmp_path, header, row):
    lonlat = field(*PLACES["berlin"], n=3)
    text = header + "\n" + "".join(row.format(lon=a, lat=b) + "\n" for a, b in lonlat)
    t = read_points_table(write(tmp_path, "p.csv", text))
    assert t.lonlat and np.allclose(t.points, lonlat, atol=0, rtol=0)


def test_extra_columns_in_front_of_stations(tmp_path):
    f = write(tmp_path, "stations.csv", "name,kind,x,y\npad one,pad,1.5,2\npad two,pad,3,4\n")
    assert read_points_csv(f, what="stations").tolist() == [[1.5, 2], [3, 4]]
    assert read_points_table(f).ids is None


def test_no_header_first_two_columns(tmp_path):
    f = write(tmp_path, "p.csv", "# comment\n1,2,label\n3,4,other\n")
    t = read_points_table(f)
    assert t.points.tolist() == [[1, 2], [3, 4]] and not t.header and t.ids is None


def test_unknown_header_lists_the_columns(tmp_path):
    f = write(tmp_path, "p.csv", "name,east,north\na,1,2\n")
    with pytest.raises(FormatError, match="no coordinate columns.*'name', 'east', 'north'"):
        read_points_table(f)
    t = read_points_table(f, x_col="East", y_col="NORTH", id_col="name")
    assert t.points.tolist() == [[1, 2]] and t.ids == ("a",)
    with pytest.raises(FormatError, match="--y-col 'up' is not a column"):
        read_points_table(f, x_col="east", y_col="up")


def test_swapped_lat_column_is_named(tmp_path):
    f = write(tmp_path, "p.csv", "lat,lon\n95.0,152.52\n13.41,152.53\n")
    with pytest.raises(FormatError, match="'lat'.*95.0.*beyond") as info:
        read_points_table(f)
    assert "are longitude and latitude swapped" not in str(info.value)
    g = write(tmp_path, "q.csv", "lon,lat\n52.52,113.40\n52.53,113.41\n")
    with pytest.raises(FormatError, match="'lat'.*swapped"):
        read_points_table(g)
    h = write(tmp_path, "r.csv", "lon,lat\n13.4,52.5\n")
    with pytest.raises(FormatError, match="x is the longitude"):
        read_points_table(h, x_col="lat", y_col="lon")


def test_cli_lonlat_csv_is_projected_and_plans(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    lonlat = field(*PLACES["berlin"], n=8, seed=1)
    write(tmp_path, "pois.csv", "id,lat,lon\n" + "".join(
        f"p{i},{float(b)!r},{float(a)!r}\n" for i, (a, b) in enumerate(lonlat)))
    write(tmp_path, "stations.csv", "name,lon,lat\nbase,13.4,52.52\n")
    assert main(["instance", "pois.csv", "--stations", "stations.csv", "--radius", "40",
                 "--budget", "3000", "--start", "13.4,52.52", "--out", "inst.json"]) == 0
    assert "CRS EPSG:32633" in capsys.readouterr().out
    inst = tp.load(tmp_path / "inst.json")
    assert inst.crs == "EPSG:32633" and inst.poi_ids == tuple(f"p{i}" for i in range(8))
    assert np.allclose(inst.to_lonlat(inst.pois), lonlat, atol=1e-9)
    assert np.allclose(inst.to_lonlat(inst.start), [13.4, 52.52], atol=1e-9)
    assert main([*PAPER_PLAN, "inst.json", "--out", "plan.json"]) == 0
    # --crs names the target CRS of a lon/lat file
    assert main(["instance", "pois.csv", "--radius", "40", "--budget", "3000",
                 "--crs", "EPSG:25833", "--out", "etrs.json"]) == 0
    assert tp.load(tmp_path / "etrs.json").crs == "EPSG:25833"


def test_cli_xy_header_in_degrees_is_refused_unless_a_crs_says_so(tmp_path, capsys,
                                                                  monkeypatch):
    monkeypatch.chdir(tmp_path)
    lonlat = field(*PLACES["quito"], n=5)
    write(tmp_path, "pois.csv",
          "x,y\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in lonlat))
    assert main(["instance", "pois.csv", "--radius", "40", "--budget", "3000"]) == 1
    assert "look like longitude/latitude degrees" in capsys.readouterr().err
    assert main(["instance", "pois.csv", "--radius", "40", "--budget", "3000",
                 "--crs", "EPSG:4326", "--out", "inst.json"]) == 0
    inst = tp.load(tmp_path / "inst.json")
    assert inst.crs == "EPSG:32717"  # UTM 17 south
    assert np.allclose(inst.to_lonlat(inst.pois), lonlat, atol=1e-9)
    # a lon/lat file with a planar stations file is an error naming the stations file
    write(tmp_path, "st.csv", "x,y\n1000,2000\n")
    assert main(["instance", "pois.csv", "--stations", "st.csv", "--radius", "40",
                 "--budget", "3000", "--crs", "EPSG:4326"]) == 1
    assert "st.csv" in capsys.readouterr().err


def test_cli_lonlat_stations_replace_those_of_a_geographic_instance(tmp_path, capsys,
                                                                    monkeypatch):
    monkeypatch.chdir(tmp_path)
    inst = tp.Instance.from_lonlat(field(*PLACES["tromso"], n=6), radius=30, budget=3000)
    tp.save(inst, tmp_path / "inst.json")
    write(tmp_path, "pads.csv", "name,lon,lat\npad,18.95,69.65\n")
    assert main(["instance", "inst.json", "--stations", "pads.csv", "--out", "new.json"]) == 0
    new = tp.load(tmp_path / "new.json")
    assert new.crs == inst.crs and np.allclose(new.to_lonlat(new.stations), [[18.95, 69.65]])
    assert main(["instance", "inst.json", "--crs", "EPSG:25833"]) == 1
    assert "--crs applies to CSV input" in capsys.readouterr().err
    planar = tp.Instance(pois=[[0, 0], [100, 0]], radius=1, budget=500)
    tp.save(planar, tmp_path / "planar.json")
    assert main(["instance", "planar.json", "--stations", "pads.csv"]) == 1
    assert "no CRS" in capsys.readouterr().err
