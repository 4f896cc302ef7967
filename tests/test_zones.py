"""No-fly zones: the obstacle-avoiding metric, plans around zones, validation, files, CLI."""

import json
import re

import networkx as nx
import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Polygon

import tourplan as tp
from tourplan.cli import main
from tourplan.results import CoverResult
from tourplan.route import Kind, Route
from tourplan.zones import Zones, admissible_cover, read_zones

BOX = [(2, -1), (4, -1), (4, 3), (2, 3)]          # a 2 x 4 box across the x axis
TRI = [(6, -2), (9, -2), (7.5, 1)]


def _own_cover(points, radius):
    """Every POI is its own service location (keeps the comparison with and without zones
    on the same locations)."""
    n = len(points)
    return CoverResult(cost=float(n), centres=points, assignment=np.arange(n), radius=radius,
                       status=tp.Status.FEASIBLE)


def _inside_any(seg: LineString, zones: Zones) -> bool:
    """An independent test of a segment entering a zone: does it meet the zone shrunk by
    a hair (touching the boundary is allowed)?"""
    return any(seg.intersects(z.buffer(-1e-7)) for z in zones.buffered)


# ------------------------------------------------------------------ the metric

def _hand_graph(zones: Zones, points: np.ndarray) -> nx.Graph:
    """The visibility graph on the points and every zone corner, its edges found by
    sampling each segment (a segment entering a zone has an open stretch inside it)."""
    corners = np.vstack([np.asarray(p.exterior.coords)[:-1] for p in zones.buffered])
    nodes = np.vstack([points, corners])
    G = nx.Graph()
    t = np.linspace(0, 1, 401)[1:-1]
    for i in range(len(nodes)):
        for j in range(i + 1, len(nodes)):
            a, b = nodes[i], nodes[j]
            xy = a + t[:, None] * (b - a)
            if not any(shapely.contains_xy(z, xy[:, 0], xy[:, 1]).any()
                       for z in zones.buffered):
                G.add_edge(i, j, weight=float(np.hypot(*(a - b))))
    return G


def test_distances_equal_networkx_shortest_paths_on_a_hand_built_visibility_graph():
    zones = Zones([BOX, TRI], buffer=0.0)
    rng = np.random.default_rng(3)
    pts = rng.uniform([-1, -3], [11, 4], size=(12, 2))
    pts = pts[~zones.inside(pts)]
    G = _hand_graph(zones, pts)
    want = np.array([[nx.dijkstra_path_length(G, i, j) for j in range(len(pts))]
                     for i in range(len(pts))])
    got = zones.matrix(pts)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(zones.pairs(pts[:-1], pts[1:]), np.diag(want, 1), rtol=1e-12)
    # the rectangular form agrees with the square one, and a path's polyline is its length
    np.testing.assert_allclose(zones.matrix(pts[:4], pts[4:]), want[:4, 4:], rtol=1e-12)
    for i, j in [(0, 1), (2, 5), (3, 7)]:
        poly = np.vstack([pts[i], zones.path(pts[i], pts[j]), pts[j]])
        assert np.hypot(*np.diff(poly, axis=0).T).sum() == pytest.approx(want[i, j], rel=1e-12)
        assert not any(_inside_any(LineString(poly[t:t + 2]), zones)
                       for t in range(len(poly) - 1))


def test_the_buffer_is_a_margin_of_at_least_the_buffer():
    zones = Zones([BOX], buffer=0.5)
    # around the box's lower side at y = -1: the path bends at y = -1.5 (mitred corner)
    assert zones.pairs([[0, 0]], [[6, 0]])[0] > Zones([BOX]).pairs([[0, 0]], [[6, 0]])[0]
    bends = zones.path([0, 0], [6, 0])
    assert shapely.distance(Polygon(BOX), shapely.points(bends)).min() >= 0.5 - 1e-12


# ------------------------------------------------------------------ validation

def _inst(**kw):
    base = dict(pois=[[0, 0], [5, 5], [10, 0]], radius=0.5, budget=100.0, start=[-2, 0],
                zones=[BOX])
    return tp.Instance(**{**base, **kw})


def test_a_poi_inside_a_zone_is_an_error_naming_it():
    with pytest.raises(ValueError, match=r"Instance.pois\[1\] \(id 'b'\) .*cannot be served"):
        _inst(pois=[[0, 0], [3, 1], [10, 0]], poi_ids=("a", "b", "c"))
    # a POI inside a zone whose disk reaches outside it is servable
    _inst(pois=[[0, 0], [2.3, 1], [10, 0]])


def test_the_start_or_a_station_inside_a_zone_is_an_error_naming_it():
    with pytest.raises(ValueError, match=r"Instance.start \(3, 0\) is inside zone 0"):
        _inst(start=[3, 0])
    with pytest.raises(ValueError, match=r"Instance.stations\[1\] .* inside zone 1"):
        _inst(stations=[[0, 2], [7.5, -1]], zones=[BOX, TRI])
    # the buffer counts: a station 0.2 from the box is inside its 0.5 margin
    with pytest.raises(ValueError, match=r"Instance.stations\[0\]"):
        _inst(stations=[[1.8, 0]], zone_buffer=0.5)
    _inst(start=[2, 0])  # on the boundary: allowed


def test_a_zone_that_is_not_a_valid_polygon_names_its_index():
    with pytest.raises(ValueError, match=r"Instance.zones\[1\] is not a valid polygon: "
                                         r"Self-intersection"):
        _inst(zones=[BOX, [(6, 0), (8, 2), (8, 0), (6, 2)]])
    with pytest.raises(ValueError, match=r"Instance.zones\[0\]"):
        _inst(zones=[[(6, 0), (7, 0)]])
    with pytest.raises(ValueError, match="zone_buffer"):
        _inst(zone_buffer=-1)


def test_no_zones_is_the_plain_instance():
    a = _inst(zones=None)
    assert a.zones is None and a == _inst(zones=[]) and "zones" not in a.to_dict()


# ------------------------------------------------------------------ plans

@st.composite
def small_cases(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(3, 7))
    x0, y0 = rng.uniform(2, 12, size=2)
    w, h = rng.uniform(1, 5, size=2)
    zone = [(x0, y0), (x0 + w, y0), (x0 + w, y0 + h), (x0, y0 + h)]
    if draw(st.booleans()):
        zone = [(x0, y0), (x0 + w, y0), (x0 + w / 2, y0 + h)]
    pois = rng.uniform(0, 16, size=(n, 2))
    z = Zones([zone], buffer=0.3)
    pois = pois[~z.inside(pois) & (shapely.distance(z.union, shapely.points(pois)) > 1e-6)]
    if len(pois) < 2 or z.inside([[0.0, 0.0]])[0]:
        return None
    return pois, zone


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_cases())
def test_a_plan_with_zones_never_crosses_one_and_is_never_shorter(case):
    if case is None:
        return
    pois, zone = case
    plain = tp.Instance(pois=pois, radius=0.5, budget=1000.0)
    zoned = plain.replace(zones=[zone], zone_buffer=0.3)
    # no wall limit: the exact tours over a few disks are proven in milliseconds, and the
    # comparison below needs both proven (a limit under load could cut one)
    kw = dict(cover=_own_cover, tour="exact", energy="leg", preset="paper")
    p0, p1 = tp.plan(plain, **kw), tp.plan(zoned, **kw)
    sim = tp.simulate(p1)
    assert sim.feasible, sim.problems
    assert sim.verified["zones"]
    pts = p1.route.points
    assert not any(_inside_any(LineString(pts[t:t + 2]), zoned.zones)
                   for t in range(len(pts) - 1))
    assert p1.length >= p0.length * (1 - 1e-9)
    # the route flown is the travel metric: its segments sum to the legs
    assert p1.route.length == pytest.approx(p1.length, rel=1e-9)


def _stations_case():
    # a wall at 4 <= x <= 6, |y| <= 5 between two groups of POIs: every tour goes round it
    pois = np.array([[0, 2], [0, -2], [10, 2], [10, -2], [12, 0]], float)
    stations = np.array([[-1, 0], [12, 0], [5, 6.5], [5, -6.5]], float)
    return tp.Instance(pois=pois, radius=0.5, budget=16.0, stations=stations, start=[-2, 0],
                       zones=[[(4, -5), (6, -5), (6, 5), (4, 5)]], zone_buffer=0.5)


@pytest.mark.parametrize("energy", ["leg", "battery", "battery-search", "exact-battery"])
def test_every_energy_method_flies_around_the_zones(energy):
    inst = _stations_case()
    p = tp.plan(inst, cover="greedy", tour="local-search", energy=energy, time_limit=20)
    sim = tp.simulate(p)
    assert sim.feasible, sim.problems
    assert p.route.mask(Kind.VIA).any()
    pts = p.route.points
    assert not any(_inside_any(LineString(pts[t:t + 2]), inst.zones)
                   for t in range(len(pts) - 1))


def test_relocation_keeps_the_locations_out_of_the_zones():
    inst = _stations_case().replace(pois=[[0, 2], [0, -2], [10, 2], [10, -2], [3.2, 0],
                                          [6.8, 1]], radius=1.0)
    p = tp.plan(inst, cover="greedy", tour="local-search", relocate="socp", energy="leg")
    assert tp.simulate(p).feasible
    assert not inst.zones.inside(p.locations).any()


def test_a_cover_centre_inside_a_zone_moves_to_the_nearest_admissible_point():
    zones = Zones([BOX])
    pois = np.array([[1.8, 0.0], [2.4, 0.2], [0.0, 0.0]])
    centres, assign = admissible_cover(zones, pois, 0.5, [[2.1, 0.1], [0.0, 0.0]], [0, 0, 1])
    assert not zones.inside(centres).any()
    assert np.hypot(*(centres[assign] - pois).T).max() <= 0.5
    assert centres[0, 0] < 2.0 and centres[0, 0] > 1.9  # just outside the box's west side
    # POIs no single admissible point serves are split among new centres
    pois = np.array([[2.3, 1.0], [1.9, 1.0], [3.7, 1.0]])
    centres, assign = admissible_cover(zones, pois, 0.45, [[3.0, 1.0]], [0, 0, 0])
    assert len(centres) == 2 and not zones.inside(centres).any()
    assert np.hypot(*(centres[assign] - pois).T).max() <= 0.45
    with pytest.raises(ValueError, match="POI 0"):
        admissible_cover(zones, [[3.0, 1.0]], 0.4, [[3.0, 1.0]], [0])


def test_the_simulator_names_the_segment_and_the_zone():
    inst = _inst(zones=[TRI, BOX])
    p = tp.plan(inst, cover=_own_cover, tour="exact", energy="leg", preset="paper")
    assert tp.simulate(p).feasible
    straight = Route(codes=p.route.codes[~p.route.mask(Kind.VIA)],
                     indices=p.route.indices[~p.route.mask(Kind.VIA)],
                     points=p.route.points[~p.route.mask(Kind.VIA)])
    sim = tp.simulate_route(inst, p.locations, p.order, straight, model="leg")
    assert not sim.feasible and sim.verified["zones"] is False
    msg = next(m for m in sim.problems if "no-fly zone" in m)
    # the first crossing segment, named with its ends, and the zone it enters
    assert re.search(r"first: segment \d+ \(.* -> .*\) enters zone [01]$", msg), msg


# ------------------------------------------------------------------ files and CLI

def test_files_round_trip_the_zones(tmp_path):
    inst = _inst(zones=[BOX, Polygon([(6, -3), (10, -3), (10, 3), (6, 3)],
                                     [[(7, -1), (9, -1), (9, 1), (7, 1)]])], zone_buffer=0.25)
    tp.save(inst, tmp_path / "i.json")
    back = tp.load(tmp_path / "i.json")
    assert back == inst and back.zone_buffer == 0.25 and len(back.zones) == 2
    assert back.zones.polygons[1].interiors
    p = tp.plan(inst, cover=_own_cover, tour="exact", energy="leg")
    tp.save(p, tmp_path / "p.json")
    q = tp.load(tmp_path / "p.json")
    assert q.instance == inst and np.array_equal(q.route.codes, p.route.codes)
    assert tp.simulate(q, instance=inst).feasible


def test_from_lonlat_projects_the_zones():
    ring = [(13.4040, 52.4755), (13.4065, 52.4755), (13.4065, 52.4790), (13.4040, 52.4790)]
    inst = tp.Instance.from_lonlat([[13.3976, 52.4772], [13.4108, 52.4730]], radius=30,
                                   budget=5000, zones=[ring], zone_buffer=20)
    assert inst.zones.buffer == 20
    back = inst.to_lonlat(np.asarray(inst.zones.polygons[0].exterior.coords)[:-1])
    np.testing.assert_allclose(back, ring, atol=1e-9)
    assert 165 < inst.zones.polygons[0].length / 2 - 389 < 175  # ~170 m x ~389 m


GEOJSON = {"type": "FeatureCollection", "features": [
    {"type": "Feature", "properties": {}, "geometry": {
        "type": "Polygon", "coordinates": [[[2, -1], [4, -1], [4, 3], [2, 3], [2, -1]]]}},
    {"type": "Feature", "properties": {}, "geometry": {
        "type": "MultiPolygon", "coordinates": [[[[6, -2], [9, -2], [7.5, 1], [6, -2]]]]}}]}
KML = """<?xml version="1.0" encoding="UTF-8"?>
<kml xmlns="http://www.opengis.net/kml/2.2"><Document><Placemark><name>box</name>
<Polygon><outerBoundaryIs><LinearRing><coordinates>
2,-1,0 4,-1,0 4,3,0 2,3,0 2,-1,0
</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>
<Placemark><Polygon><outerBoundaryIs><LinearRing><coordinates>6,-2 9,-2 7.5,1 6,-2
</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark></Document></kml>
"""
WKT = "POLYGON ((2 -1, 4 -1, 4 3, 2 3, 2 -1))\nPOLYGON ((6 -2, 9 -2, 7.5 1, 6 -2))\n"


@pytest.mark.parametrize("name,text", [("z.geojson", json.dumps(GEOJSON)), ("z.kml", KML),
                                       ("z.wkt", WKT)])
def test_cli_zones_from_geojson_kml_and_wkt(tmp_path, monkeypatch, capsys, name, text):
    monkeypatch.chdir(tmp_path)
    (tmp_path / name).write_text(text)
    (tmp_path / "pois.csv").write_text("x,y\n0,0\n5,5\n10,0\n")
    assert [len(np.asarray(p.exterior.coords)) for p in read_zones(tmp_path / name)] == [5, 4]
    assert main(["instance", "pois.csv", "--radius", "0.5", "--budget", "100",
                 "--start=-2,0", "--zones", name, "--zone-buffer", "0.1", "--out", "i.json"]) == 0
    assert "2 no-fly zone(s), buffer 0.1" in capsys.readouterr().out
    inst = tp.load("i.json")
    assert inst.zones == Zones([BOX, TRI], 0.1)
    assert main(["plan", "i.json", "--cover", "greedy", "--tour", "local-search", "--energy",
                 "leg", "--out", "p.json", "--plot", "p.png"]) == 0
    assert tp.simulate(tp.load("p.json")).verified["zones"]


def test_cli_zones_errors_name_the_file(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "pois.csv").write_text("x,y\n0,0\n5,5\n")
    (tmp_path / "pt.geojson").write_text(json.dumps({"type": "Point", "coordinates": [1, 2]}))
    (tmp_path / "bad.wkt").write_text("POLYGON ((0 0, 1 1, 1 0, 0 1, 0 0))\n")
    for f, want in (("pt.geojson", "not a Polygon"), ("bad.wkt", "zones[0] is not a valid")):
        code = main(["instance", "pois.csv", "--radius", "0.5", "--budget", "100",
                     "--start=-2,0", "--zones", f])
        assert code != 0
        err = capsys.readouterr().err
        assert f in err and want in err


def test_the_field_docs_show_the_example_zone_file():
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    text = (root / "docs" / "field.md").read_text()
    block = text.split("```json\n", 1)[1].split("```", 1)[0]
    assert json.loads(block) == json.loads((root / "examples" / "field_zones.geojson")
                                           .read_text())
    assert "tourplan export field_zoned_plan.json --out field_zoned.plan" in text
    assert (root / "docs" / "field_zoned.png").stat().st_size > 10_000


@st.composite
def segments_and_stars(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    polys = []
    for _ in range(draw(st.integers(1, 3))):
        k = int(rng.integers(3, 12))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = rng.uniform(0.5, 3, k)
        c = rng.uniform(0, 10, 2)
        polys.append(Polygon(c + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])))
    polys = [p for p in polys if p.is_valid and p.area > 0.1] or [Polygon(BOX)]
    z = Zones(polys)
    # segments between random points, zone corners and points on the zones' edges
    corners = np.vstack([np.asarray(p.exterior.coords)[:-1] for p in polys])
    pts = np.vstack([rng.uniform(-2, 12, (20, 2)), corners,
                     [p.exterior.interpolate(t, normalized=True).coords[0]
                      for p in polys for t in (0.3, 0.7)]])
    i, j = rng.integers(0, len(pts), (2, 60))
    return z, pts[i], pts[j]


@settings(max_examples=40, deadline=None)
@given(segments_and_stars())
def test_the_planners_crossing_test_agrees_with_shapely(case):
    z, P, Q = case
    mine = z.blocked(P, Q)

    lines = [LineString([p, q]) if not np.array_equal(p, q) else shapely.Point(p)
             for p, q in zip(P, Q, strict=True)]
    def enters(g, depth):
        return any(g.intersects(b.buffer(-depth)) for b in z.buffered)

    deep = np.array([enters(g, 1e-6) for g in lines])     # enters by more than 1e-6
    hair = np.array([enters(g, 1e-12) for g in lines])    # enters at all (up to rounding)
    assert not (mine & ~hair).any()                      # never blocks a free segment
    assert not (~mine & deep).any()                      # never lets one through a zone


def test_check_bounds_measures_tours_around_the_zones():
    from tourplan.bounds import REFUTED, check_bounds

    inst = _inst(zones=[TRI, BOX], pois=[[0, 0], [5, 5], [10, 0], [5, -4], [8, 3]])
    p = tp.plan(inst, cover=_own_cover, tour="exact", energy="leg")  # no wall limit: 5 POIs
    tour_checks = [c for c in check_bounds(p, time_limit=10) if c.stage == "tour"]
    assert tour_checks and all(c.verdict != REFUTED for c in tour_checks), tour_checks
