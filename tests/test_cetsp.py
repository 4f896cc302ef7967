"""Close-enough TSP benchmark files: the reader, the instance, plans against proven optima,
and the ``cetsp`` gap family."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import tourplan as tp
from tourplan import report
from tourplan.cetsp import (
    OVERLAP_RATIOS,
    read_best_known,
    read_cetsp,
    unbinding_budget,
)
from tourplan.report import families
from tourplan.report.rendering import best_known_table

DATA = Path(__file__).parent / "data" / "cetsp"
BEST = {b.key: b for b in read_best_known(DATA / "BEST_KNOWN.json")}
SHIPPED = sorted(DATA.glob("*.txt"))


# ------------------------------------------------------------------------- reading
@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_reads_each_shipped_file(path):
    f = read_cetsp(path)
    # every non-comment, non-blank line is one target
    lines = [ln for ln in path.read_text().splitlines() if ln.strip()
             and not ln.strip().startswith("//")]
    assert f.targets.shape == (len(lines), 2)
    assert f.targets[0].tolist() == [float(t) for t in lines[0].split()[:2]]
    assert f.radius == float(lines[0].split()[3]) and f.radius > 0
    assert f.name == path.stem
    assert not f.targets.flags.writeable and not f.depot.flags.writeable
    # BEST_KNOWN's target counts agree with the files
    for b in BEST.values():
        if b.file == path.name:
            assert b.targets == len(f.targets)


def test_best_known_lists_the_21_instances():
    assert len(BEST) == 21
    assert sum(b.proven_optimum is not None for b in BEST.values()) == 11
    assert {b.radius_factor for b in BEST.values()} == set(OVERLAP_RATIOS.values())


def test_instance_radius_start_and_budget_as_the_readme_defines():
    inst = tp.Instance.from_cetsp(DATA / "kroD100.txt", radius_factor=0.5)
    assert inst.n == 99 and inst.k == 0
    assert inst.radius == pytest.approx(7.798 * 0.5)
    assert inst.start.tolist() == [2.78, 1.65]  # '//Depot: 2.78, 1.65, 0'
    assert inst.pois[0].tolist() == [29.95, 2.64]  # x, y of '29.95 2.64 1.7 7.798 31'
    assert inst.budget == unbinding_budget(inst.pois, inst.start, inst.radius)
    assert inst.name == "cetsp kroD100 rf=0.5"
    # the default factor is the file's radius; a budget given is kept
    other = tp.Instance.from_cetsp(DATA / "kroD100.txt", budget=1000.0, name="k")
    assert other.radius == 7.798 and other.budget == 1000.0 and other.name == "k"


def test_unbinding_budget_exceeds_any_tour_through_the_stops():
    inst = tp.Instance.from_cetsp(DATA / "rat195.txt", radius_factor=1.5)
    rng = np.random.default_rng(0)
    # the worst closed tour: n + 1 legs each as long as the grown bounding box's diagonal
    lo = np.vstack([inst.pois, inst.start]).min(axis=0) - inst.radius
    hi = np.vstack([inst.pois, inst.start]).max(axis=0) + inst.radius
    assert inst.budget > (inst.n + 1) * math.hypot(*(hi - lo))
    stops = inst.pois + rng.uniform(-1, 1, inst.pois.shape) * inst.radius / 2
    tour = np.vstack([inst.start, stops[rng.permutation(inst.n)], inst.start])
    assert np.hypot(*np.diff(tour, axis=0).T).sum() < inst.budget


@pytest.mark.parametrize("factor", [0, -1.0, math.nan, True, "0.5"])
def test_bad_radius_factor_is_refused(factor):
    with pytest.raises(ValueError, match="radius_factor"):
        tp.Instance.from_cetsp(DATA / "kroD100.txt", radius_factor=factor)


GOOD = "//header\n1 2 0 1.5 3\n\n4 5 0 1.5 3\n//Depot: 0, 0, 0\n"


@pytest.mark.parametrize("text, line, what", [
    ("1 2 0 1.5\n//Depot: 0, 0, 0\n", 1, "5"),
    ("1 2 0 1.5 3\n4 x 0 1.5 3\n//Depot: 0, 0, 0\n", 2, "y 'x' is not a number"),
    ("1 2 0 0 3\n//Depot: 0, 0, 0\n", 1, "must be > 0"),
    ("1 2 0 inf 3\n//Depot: 0, 0, 0\n", 1, "not finite"),
    ("1 2 0 1 3\n//Depot: 0, 0, 0\n//Depot: 1, 1, 0\n", 3, "second depot"),
    ("1 2 0 1 3\n//Depot: 0\n", 2, "depot needs"),
    ("1 2 0 1 3\n//Depot: a, 0, 0\n", 2, "depot x"),
])
def test_malformed_file_names_file_and_line(tmp_path, text, line, what):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(tp.FormatError, match=f"bad.txt:{line}: .*{what}"):
        read_cetsp(path)
    with pytest.raises(tp.FormatError, match=f"bad.txt:{line}:"):
        tp.Instance.from_cetsp(path)


@pytest.mark.parametrize("text, what", [
    ("//Depot: 0, 0, 0\n", "no target lines"),
    ("1 2 0 1 3\n", "no depot"),
])
def test_file_without_targets_or_depot_is_refused(tmp_path, text, what):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(tp.FormatError, match=f"bad.txt: {what}"):
        read_cetsp(path)


def test_good_file_with_comments_and_blank_lines(tmp_path):
    path = tmp_path / "ok.txt"
    path.write_text(GOOD)
    f = read_cetsp(path)
    assert f.targets.tolist() == [[1, 2], [4, 5]] and f.radius == 1.5
    assert f.depot.tolist() == [0, 0]


def test_malformed_best_known_is_refused(tmp_path):
    path = tmp_path / "BEST_KNOWN.json"
    path.write_text(json.dumps({"instances": {"a": {"file": "a.txt", "radius_factor": 1}}}))
    with pytest.raises(tp.FormatError, match=r"BEST_KNOWN.json: instances\['a'\] misses"):
        read_best_known(path)
    path.write_text(json.dumps({"instances": {"a": {"file": "a.txt", "radius_factor": 1,
                                                    "targets": 2, "best_known": "x"}}}))
    with pytest.raises(tp.FormatError, match="best_known must be a number"):
        read_best_known(path)
    path.write_text("{")
    with pytest.raises(tp.FormatError, match="not a JSON file"):
        read_best_known(path)


# ------------------------------------------------------------------------- plans
@pytest.mark.parametrize("key", ["kroD100_or30", "kroD100_or10"])
def test_plan_covers_every_poi_and_is_not_below_the_proven_optimum(key):
    b = BEST[key]
    inst = tp.Instance.from_cetsp(DATA / b.file, b.radius_factor)
    p = tp.plan(inst, cover="fastcover+", tour="local-search", relocate=True, energy="leg",
                time_limit=None, seed=0, preset="paper")
    sim = tp.simulate(p)
    assert sim.feasible, sim
    # every POI within the radius of a stop, checked here as well as by the simulator
    d = np.hypot(*(inst.pois[:, None, :] - np.asarray(p.locations)[None, :, :]).T)
    assert (d.min(axis=0) <= inst.radius * (1 + 1e-9)).all()
    # a feasible plan is a CETSP tour: never shorter than a proven optimum (published to
    # 3 decimals, so up to half a unit of the last digit)
    assert b.proven_optimum is not None
    assert p.length >= b.proven_optimum - 5e-4
    assert p.length >= b.best_known - 5e-4
    assert p.length <= 1.2 * b.best_known  # and a sensible plan, not a detour


# ------------------------------------------------------------------------- gap family
def test_cetsp_family_reads_the_shipped_entries():
    specs = families.instances(["cetsp"])
    keys = {s.label.split()[1] for s in specs}
    assert keys == {k for k, b in BEST.items() if (DATA / b.file).is_file()}
    for s in specs:
        b = BEST[s.label.split()[1]]
        assert s.family == "cetsp" and s.n == b.targets
        assert s.instance.radius == read_cetsp(DATA / b.file).radius * b.radius_factor
        assert families.cetsp_reference(s.label) == (b.best_known, b.proven_optimum)
    assert families.cetsp_reference("paper n=10 B=10% C=7% seed=0") is None


def test_cetsp_family_without_best_known_is_refused(tmp_path):
    with pytest.raises(tp.FormatError, match="no BEST_KNOWN.json"):
        families.instances([f"cetsp:{tmp_path}"])
    (tmp_path / "BEST_KNOWN.json").write_text(json.dumps({"instances": {}}))
    with pytest.raises(tp.FormatError, match="none of the files"):
        families.instances([f"cetsp:{tmp_path}"])


def test_cetsp_gap_family_reports_ours_over_best_known(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    (data / "tiny.txt").write_text("//five targets\n0 0 1 1 3\n10 0 1 1 3\n\n10 10 0 1 2\n"
                                   "0 10 0 1 1\n5 5 0 1 1\n//Depot: -2, 5, 0\n")
    (data / "BEST_KNOWN.json").write_text(json.dumps({"instances": {
        "tiny_or10": {"file": "tiny.txt", "radius_factor": 0.5, "targets": 5,
                      "best_known": 20.0, "proven_optimum": None},
        "absent": {"file": "absent.txt", "radius_factor": 1, "targets": 5,
                   "best_known": 1.0}}}))
    rows = report.sweep([f"cetsp:{data}"], stages=("energy",), time_limit=60.0,
                        progress=False, methods={"energy": ("leg",), "energy_models": ("leg",)})
    table = best_known_table(rows)
    leg = [r for r in rows if r.stage == "energy" and r.model == "leg" and r.cost is not None]
    assert leg and len(table) == len(leg)
    for d in table:
        assert d["best_known"] == 20.0 and d["proven_optimum"] is None
        assert d["ratio_best"] == pytest.approx(d["ours"] / 20.0) and d["ours"] >= 20.0
    out = report.render(rows, tmp_path / "out")
    md = out["report.md"].read_text()
    assert "## Ours / best known (close-enough TSP)" in md
    assert f"{table[0]['ratio_best']:.4f}" in md
    assert "Ours / best known" in out["report.html"].read_text()
    # additive: a report without cetsp rows has no such section
    for r in rows:
        r.family = "file"
    assert "best known" not in report.render(rows, tmp_path / "plain")["report.md"].read_text()


def test_per_target_radii_are_read_and_scaled(tmp_path):
    path = tmp_path / "mixed.txt"
    path.write_text("1 2 0 1.5 3\n4 5 0 2.5 3\n//Depot: 0, 0, 0\n")
    f = read_cetsp(path)
    np.testing.assert_array_equal(f.radius, [1.5, 2.5])
    inst = tp.Instance.from_cetsp(path, radius_factor=2.0)
    np.testing.assert_array_equal(inst.radius, [3.0, 5.0])
    assert not inst.uniform_radius
