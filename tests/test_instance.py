import json
import math

import numpy as np
import pytest

import tourplan as tp

GOOD = dict(pois=[[0.0, 1.0], [2.0, 3.0]], radius=1.0, budget=5.0, stations=[[1.0, 1.0]],
            start=(0.0, 0.0))


def test_fields_are_readonly_float_copies():
    pois = np.array([[0, 1], [2, 3]])
    inst = tp.Instance(pois=pois, radius=1, budget=5)
    assert inst.pois.dtype == float and inst.stations.shape == (0, 2)
    pois[0, 0] = 99
    assert inst.pois[0, 0] == 0.0
    with pytest.raises(ValueError):
        inst.pois[0, 0] = 1.0
    with pytest.raises(AttributeError):
        inst.radius = 2.0


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("pois", [], "Instance.pois needs at least 1"),
        ("pois", [[0.0, float("nan")]], "Instance.pois[0] is not finite"),
        ("pois", [[0.0, 1.0], [float("inf"), 1.0]], "Instance.pois[1] is not finite"),
        ("pois", [1.0, 2.0], "Instance.pois must have shape (n, 2)"),
        ("pois", [[1.0, 2.0, 3.0]], "Instance.pois must have shape (n, 2)"),
        ("pois", [["a", "b"]], "Instance.pois must be an array"),
        ("radius", 0.0, "Instance.radius must be finite and > 0, got 0.0"),
        ("radius", -1.0, "Instance.radius must be finite and > 0, got -1.0"),
        ("radius", float("nan"), "Instance.radius must be finite and > 0, got nan"),
        ("radius", "big", "Instance.radius must be a number"),
        ("budget", 0, "Instance.budget must be finite and > 0, got 0.0"),
        ("budget", float("inf"), "Instance.budget must be finite and > 0, got inf"),
        ("stations", [[0.0, float("nan")]], "Instance.stations[0] is not finite"),
        ("stations", [[1.0]], "Instance.stations must have shape (n, 2)"),
        ("start", (0.0,), "Instance.start must be an (x, y) pair"),
        ("start", (0.0, float("nan")), "Instance.start is not finite"),
        ("name", 3, "Instance.name must be a string"),
    ],
)
def test_validation_names_field_and_value(field, value, words):
    with pytest.raises(ValueError) as err:
        tp.Instance(**{**GOOD, field: value})
    assert words in str(err.value)


def test_zero_stations_is_valid():
    inst = tp.Instance(**{**GOOD, "stations": []})
    assert inst.k == 0 and inst.stations.shape == (0, 2)


def test_coordinates_too_large_for_radius_are_rejected():
    with pytest.raises(ValueError, match="cannot be resolved"):
        tp.Instance(**{**GOOD, "pois": [[1e12, 0.0]], "radius": 1e-3})


def test_replace_validates_and_copies():
    inst = tp.Instance(**GOOD)
    other = inst.replace(budget=7.0)
    assert other.budget == 7.0 and inst.budget == 5.0
    assert np.array_equal(other.pois, inst.pois)
    assert other != inst and inst.replace() == inst
    with pytest.raises(ValueError, match="Instance.budget"):
        inst.replace(budget=-1)


def test_paper_setup():
    inst = tp.Instance.paper(n=200, budget_pct=10, stations_pct=7, seed=0)
    assert inst.n == 200 and inst.k == 175  # 7 % of 2500
    assert inst.radius == 1.0 and tuple(inst.start) == (0.0, 0.0)
    assert inst.budget == pytest.approx(0.10 * 50 * math.sqrt(2))
    assert np.abs(inst.pois).max() <= 25 and np.abs(inst.stations).max() <= 25
    assert tp.Instance.paper(n=100, stations_pct=5).k == 125
    assert tp.Instance.paper(seed=3) == tp.Instance.paper(seed=3)
    assert tp.Instance.paper(seed=3) != tp.Instance.paper(seed=4)
    with pytest.raises(ValueError, match="n must be an integer >= 1"):
        tp.Instance.paper(n=0)


def test_paper_does_not_touch_global_rng():
    np.random.seed(5)  # noqa: NPY002  (the legacy global state is what must stay untouched)
    before = np.random.random()  # noqa: NPY002
    np.random.seed(5)  # noqa: NPY002
    tp.Instance.paper(n=50, seed=1)
    assert np.random.random() == before  # noqa: NPY002


def test_json_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(1)
    inst = tp.Instance(pois=rng.normal(size=(30, 2)) * 1e3, radius=0.1 + rng.random(),
                       budget=1 / 3, stations=rng.normal(size=(7, 2)), start=(1 / 7, -2 / 3),
                       name="round trip")
    path = tp.save(inst, tmp_path / "inst.json")
    back = tp.load(path)
    assert back == inst
    assert back.pois.tobytes() == inst.pois.tobytes()


def test_json_round_trip_no_stations(tmp_path):
    inst = tp.Instance(pois=[[0.5, 0.5]], radius=1, budget=2)
    assert tp.load(tp.save(inst, tmp_path / "i.json")) == inst


@pytest.mark.parametrize(
    "text, words",
    [
        ("{not json", "invalid JSON at line 1 column 2"),
        ("[1, 2]", "expected a JSON object"),
        ('{"pois": [[0, 0]], "radius": 1}', "missing field(s) 'budget'"),
        ('{"pois": [[0, 0]], "radius": 1, "budget": 1, "colour": 3}', "unknown field(s) 'colour'"),
        ('{"pois": [[0, 0]], "radius": -1, "budget": 1}', "Instance.radius must be finite and > 0"),
        ('{"pois": [[0]], "radius": 1, "budget": 1}', "Instance.pois must have shape"),
        ('{"format": "tourplan.other", "pois": [], "radius": 1, "budget": 1}',
         "unknown format 'tourplan.other'"),
    ],
)
def test_malformed_files_say_what_and_where(tmp_path, text, words):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(tp.FormatError) as err:
        tp.load(path)
    assert words in str(err.value) and "bad.json" in str(err.value)


def test_saved_file_is_plain_json(tmp_path):
    path = tp.save(tp.Instance(**GOOD), tmp_path / "i.json")
    data = json.loads(path.read_text())
    assert data["format"] == "tourplan.instance" and data["stations"] == [[1.0, 1.0]]
