"""Per-POI radii (issue 21 item 2): instance, covers, relocation, simulator, files, plots, CLI.

The exact cover with per-POI radii is checked against a brute force that shares
none of its candidate logic: a fine grid of centres over the plane and a
set-cover ILP over them (scipy's HiGHS).  A grid is a subset of the plane, so
its optimum can never beat the true one: ``ilp <= grid`` must hold on every
instance, and a missing candidate type would show as ``ilp > grid``.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import LinearConstraint, milp
from scipy.sparse import csr_matrix

import tourplan as tp
from tourplan.cli import main
from tourplan.cover.candidates import build


def grid_cover_optimum(P: np.ndarray, R: np.ndarray, h: float) -> int:
    """The fewest centres of an ``h`` grid (plus the POIs) serving every POI within its r_i."""
    lo, hi = P.min(axis=0) - R.max(), P.max(axis=0) + R.max()
    xs, ys = np.arange(lo[0], hi[0] + h, h), np.arange(lo[1], hi[1] + h, h)
    C = np.vstack([np.column_stack([g.ravel() for g in np.meshgrid(xs, ys)]), P])
    A = np.hypot(*(C[:, None, :] - P[None, :, :]).transpose(2, 0, 1)) <= R[None, :]
    keep = A.any(axis=1)
    A = A[keep].T.astype(float)  # POIs x centres
    res = milp(c=np.ones(A.shape[1]), integrality=np.ones(A.shape[1]),
               constraints=LinearConstraint(csr_matrix(A), lb=1, ub=np.inf),
               bounds=(0, 1))
    assert res.status == 0
    return int(round(res.fun))


# ----------------------------------------------------------------------------- the instance
def test_instance_keeps_per_poi_radii_and_collapses_uniform_ones():
    inst = tp.Instance(pois=[[0, 0], [3, 0], [6, 0]], radius=[1, 2, 0.5], budget=20)
    np.testing.assert_array_equal(inst.radii, [1, 2, 0.5])
    assert not inst.uniform_radius and inst.min_radius == 0.5 and inst.max_radius == 2
    with pytest.raises(ValueError):
        inst.radius[0] = 5  # read-only
    same = tp.Instance(pois=[[0, 0], [3, 0]], radius=[1.5, 1.5], budget=20)
    assert same.radius == 1.5 and same.uniform_radius
    np.testing.assert_array_equal(same.radii, [1.5, 1.5])
    assert "per POI" in repr(inst)


@pytest.mark.parametrize("radius, match", [
    ([1, 2], r"Instance.radius has 2 radii for 3 POIs"),
    ([1, -1, 2], r"Instance.radius\[1\] must be finite and > 0"),
    ([1, True, 2], r"Instance.radius\[1\] must be a number"),
    ([1, float("nan"), 2], r"Instance.radius\[1\]"),
    ([[1, 2, 3]], r"1-D sequence"),
])
def test_bad_per_poi_radii_name_the_entry(radius, match):
    with pytest.raises(ValueError, match=match):
        tp.Instance(pois=[[0, 0], [3, 0], [6, 0]], radius=radius, budget=20)


def test_per_poi_radii_round_trip_through_files(tmp_path):
    inst = tp.Instance(pois=[[0, 0], [3, 0], [6, 0]], radius=[1, 2, 0.5], budget=20, name="r")
    path = tmp_path / "inst.json"
    tp.save(inst, path)
    assert json.loads(path.read_text())["radius"] == [1, 2, 0.5]
    assert tp.load(path) == inst
    plan = tp.plan(inst, cover="greedy", tour="local-search", energy="leg")
    tp.save(plan, tmp_path / "plan.json")
    back = tp.load(tmp_path / "plan.json")
    assert back.instance == inst and tp.simulate(back).feasible
    np.testing.assert_array_equal(back.cover.radius, [1, 2, 0.5])


def test_a_file_with_a_bad_radius_entry_names_it(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"pois": [[0, 0], [1, 1]], "radius": [1, "x"], "budget": 5}))
    with pytest.raises(tp.FormatError, match=r"radius"):
        tp.load(path)


# ----------------------------------------------------------------------------- the covers
def test_intersection_candidates_by_hand():
    # circles of radius 1 about (0, 0) and 2.5 about (3, 0) meet: one disk serves both
    assert tp.cover([[0, 0], [3, 0]], [1, 2.5], "ilp").cost == 1
    # three disks meeting only near the intersection (0.65, 0.76) of the first two circles
    h = np.sqrt(1 - 0.65**2)
    P3 = [[0, 0], [2.5, 0], [0.65, h + 0.999]]
    res = tp.cover(P3, [1, 2, 1], "ilp")
    assert res.cost == 1 and np.allclose(res.centres[0], [0.65, h], atol=1e-3)
    # 1 + 1.9 < 3: they do not
    assert tp.cover([[0, 0], [3, 0]], [1, 1.9], "ilp").cost == 2
    # one disk inside the other: the small disk's centre serves both
    res = tp.cover([[0, 0], [1, 0]], [5, 0.5], "ilp")
    assert res.cost == 1
    cs = build(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([5.0, 0.5]))
    assert len(cs.centres) == 1 and np.allclose(cs.centres[0], [1, 0])


def test_a_repeated_poi_keeps_its_smallest_radius():
    # POI (0, 0) twice, with r = 3 and r = 0.1: a disk at (2, 0) serves (2, 0) but not it
    res = tp.cover([[0, 0], [0, 0], [2, 0]], [3, 0.1, 0.1], "ilp")
    assert res.cost == 2


@settings(max_examples=15)
@given(st.integers(0, 2**32 - 1), st.integers(2, 7))
def test_ilp_with_per_poi_radii_is_never_beaten_by_a_grid(seed, n):
    rng = np.random.default_rng(seed)
    P = rng.uniform(0, 4, (n, 2))
    R = rng.uniform(0.3, 2.0, n)
    exact = tp.cover(P, R, "ilp")
    assert exact.status == tp.Status.OPTIMAL
    greedy = tp.cover(P, R, "greedy")
    assert exact.cost <= greedy.cost
    assert exact.cost <= grid_cover_optimum(P, R, h=0.1)
    # every POI within its own radius (the contract checked it; again, independently)
    d = np.hypot(*(exact.centres[exact.assignment] - P).T)
    assert (d <= R * (1 + 1e-9) + 1e-12).all()
    # monotone in the radii
    assert tp.cover(P, R.max(), "ilp").cost <= exact.cost <= tp.cover(P, R.min(), "ilp").cost


def test_lower_bounds_with_per_poi_radii_stay_below_the_optimum():
    from formulations import disk_cover

    rng = np.random.default_rng(7)
    P = rng.uniform(0, 12, (60, 2))
    R = rng.uniform(0.5, 1.5, 60)
    opt = tp.cover(P, R, "ilp")
    assert opt.status == tp.Status.OPTIMAL
    for method in ("packing", "lp"):
        assert disk_cover.lower_bound(P, R, method=method).value <= opt.cost


@pytest.mark.parametrize("method", ["fastcover+", "fastcover", "fastcover++", "liu-lu"])
def test_one_radius_covers_say_so(method):
    with pytest.raises(ValueError, match=re.escape(f"{method!r} needs one radius")):
        tp.cover([[0, 0], [3, 0]], [1, 2], method)


# ----------------------------------------------------------------------------- the pipeline
def per_poi_instance(seed: int, n: int = 40) -> tp.Instance:
    rng = np.random.default_rng(seed)
    return tp.Instance(pois=rng.uniform(0, 15, (n, 2)), radius=rng.uniform(0.3, 2.0, n),
                       budget=40.0, stations=rng.uniform(0, 15, (4, 2)), name=f"radii {seed}")


@pytest.mark.parametrize("seed", [0, 1])
def test_plans_with_per_poi_radii_serve_every_poi_within_its_own_radius(seed):
    inst = per_poi_instance(seed)
    for kw in (dict(cover="greedy", tour="local-search", energy="leg"),
               dict(cover="greedy", tour="local-search", energy="leg", relocate=True),
               dict(cover="ilp", tour="local-search", energy="battery")):
        plan = tp.plan(inst, **kw)
        assert tp.simulate(plan).feasible, kw
        d = np.hypot(*(plan.locations[plan.assignment] - inst.pois).T)
        assert (d <= inst.radii * (1 + 1e-9) + 1e-9).all(), kw


def test_relocation_moves_into_each_pois_own_disk():
    inst = per_poi_instance(3)
    before = tp.plan(inst, cover="greedy", tour="local-search", energy="leg", relocate=False)
    after = tp.plan(inst, cover="greedy", tour="local-search", energy="leg", relocate=True)
    assert after.length <= before.length + 1e-9
    # the small-radius POIs bind: relocation must keep them within their own r_i, not r_max
    d = np.hypot(*(after.locations[after.assignment] - inst.pois).T)
    assert (d <= inst.radii * (1 + 1e-9) + 1e-9).all()


def test_the_default_covers_take_per_poi_radii():
    inst = per_poi_instance(4, n=20)
    plan = tp.plan(inst, energy="leg")  # the default preset's cover
    assert tp.simulate(plan).feasible
    assert tp.cover(inst.pois, inst.radius, "auto").cost == plan.cover.cost
    # the paper's FastCover+ needs one radius: its preset says so, by name
    with pytest.raises(ValueError, match="'fastcover\\+' needs one radius"):
        tp.plan(inst, preset="paper")
    # the library's default for a bare cover (and min_budget's locations) is greedy
    from tourplan.cover import default_cover
    assert default_cover(inst.radius) == "greedy" and default_cover(1.0) == "fastcover+"


def test_the_simulator_checks_each_pois_own_radius(tmp_path):
    # a plan made for r = 2 everywhere, claimed for an instance where POI 1 has r = 0.5
    inst = tp.Instance(pois=[[0, 0], [3, 0]], radius=2.0, budget=50)
    plan = tp.plan(inst, cover="greedy", tour="local-search", energy="leg")
    assert plan.cover.cost == 1
    data = json.loads(json.dumps(plan.to_dict()))
    data["instance"]["radius"] = [2.0, 0.5]
    data["stages"][0]["result"]["radius"] = [2.0, 0.5]
    path = tmp_path / "forged.json"
    path.write_text(json.dumps(data))
    report = tp.simulate(tp.load(path))
    assert not report.feasible
    assert any("r = 0.5" in e for e in report.problems), report.problems


def test_plots_draw_each_pois_disk(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from tourplan import plot

    drawn = []
    real = plot._disks
    monkeypatch.setattr(plot, "_disks", lambda ax, centres, radius, **kw: (
        drawn.append((np.asarray(centres), np.broadcast_to(radius, (len(centres),)))),
        real(ax, centres, radius, **kw)))
    inst = per_poi_instance(5, n=12)
    plan = tp.plan(inst, cover="greedy", tour="local-search", energy="leg", relocate=False)
    ax = plot.plot_plan(plan)
    (centres, radii), = drawn
    np.testing.assert_array_equal(centres, inst.pois)
    np.testing.assert_array_equal(radii, inst.radii)
    ax.figure.savefig(tmp_path / "plan.png")
    plt.close(ax.figure)


# ----------------------------------------------------------------------------- CSV and CLI
def test_a_radius_column_gives_per_poi_radii(tmp_path, capsys):
    csv = tmp_path / "pois.csv"
    csv.write_text("id,x,y,radius\na,0,0,1\nb,3,0,2.5\nc,9,0,0.5\n")
    out = tmp_path / "inst.json"
    assert main(["instance", str(csv), "--budget", "40", "--out", str(out)]) == 0
    inst = tp.load(out)
    np.testing.assert_array_equal(inst.radius, [1, 2.5, 0.5])
    assert inst.poi_ids == ("a", "b", "c")
    assert "per POI" in capsys.readouterr().out
    # --radius gives every POI one radius instead
    assert main(["instance", str(csv), "--radius", "1", "--budget", "40", "--out", str(out)]) == 0
    assert tp.load(out).radius == 1.0
    # --radius-col picks another column
    csv2 = tmp_path / "pois2.csv"
    csv2.write_text("x,y,sense\n0,0,1\n3,0,2.5\n")
    assert main(["instance", str(csv2), "--radius-col", "sense", "--budget", "40",
                 "--out", str(out)]) == 0
    np.testing.assert_array_equal(tp.load(out).radius, [1, 2.5])
    assert main(["plan", str(out), "--cover", "greedy", "--tour", "local-search",
                 "--energy", "leg"]) == 0


def test_a_bad_radius_cell_names_file_and_line(tmp_path, capsys):
    csv = tmp_path / "pois.csv"
    csv.write_text("x,y,radius\n0,0,1\n3,0,wide\n")
    assert main(["instance", str(csv), "--budget", "40"]) != 0
    err = capsys.readouterr().err
    assert "pois.csv:3" in err and "radius" in err


def test_geojson_export_carries_each_pois_radius(tmp_path):
    lonlat = [[13.400, 52.520], [13.402, 52.521], [13.405, 52.519]]
    inst = tp.Instance.from_lonlat(lonlat, radius=[30, 60, 45], budget=5000)
    plan = tp.plan(inst, cover="greedy", tour="local-search", energy="leg")
    out = tmp_path / "plan.geojson"
    tp.export(plan, out, "geojson")
    pois = [f for f in json.loads(out.read_text())["features"]
            if f["properties"]["what"] == "poi"]
    assert [f["properties"]["radius"] for f in pois] == [30, 60, 45]
