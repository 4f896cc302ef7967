"""File readers: every malformed input is a FormatError naming the file (and the field), and
the CLI answers it with one line and a non-zero exit, never a traceback."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import tourplan as tp
from tourplan.cli import main
from tourplan.io import read_points_csv

ROOT = Path(__file__).resolve().parent.parent
INST = tp.Instance(pois=[[0.0, 0.0], [1.0, 1.0], [3.0, 0.5]], radius=1.0, budget=5.0,
                   stations=[[2.0, 2.0]], name="small")
GOOD = json.dumps(INST.to_dict())


def _plan_text():
    return tp.plan(INST, preset="paper").to_json()


def _sub(text, old, new):
    assert old in text, old
    return text.replace(old, new, 1)


# name -> bytes of a malformed file (given where tourplan JSON is expected)
CORPUS = {
    "empty.json": b"",
    "spaces.json": b"   \n ",
    "truncated.json": GOOD[:40].encode(),
    "not_json.json": b"{oops",
    "csv_as_json.json": b"x,y\n0,0\n1,1\n",
    "tsv_as_json.json": b"x\ty\n0\t0\n",
    "latin1.json": GOOD.replace('"small"', '"caf\u00e9"').encode("latin-1"),
    "binary.json": bytes(range(256)) * 4,
    "utf16.json": GOOD.encode("utf-16"),
    "deep_list.json": b"[" * 200000 + b"]" * 200000,
    "deep_field.json": _sub(GOOD, '"pois": [', '"pois": ' + "[" * 5000 + "[").encode(),
    "huge_float.json": _sub(GOOD, '"radius": 1.0', '"radius": 1e400').encode(),
    "huge_int.json": _sub(GOOD, '"budget": 5.0', '"budget": 1' + "0" * 400).encode(),
    "longest_int.json": _sub(GOOD, '"budget": 5.0', '"budget": 1' + "0" * 6000).encode(),
    "huge_coord.json": _sub(GOOD, "[3.0, 0.5]", "[3e300, 0.5]").encode(),
    "int_coord_huge.json": _sub(GOOD, "[3.0, 0.5]", "[1" + "0" * 400 + ", 0.5]").encode(),
    "nan.json": _sub(GOOD, '"radius": 1.0', '"radius": NaN').encode(),
    "infinity.json": _sub(GOOD, '"budget": 5.0', '"budget": -Infinity').encode(),
    "nan_coord.json": _sub(GOOD, "[3.0, 0.5]", "[NaN, 0.5]").encode(),
    "string_number.json": _sub(GOOD, '"radius": 1.0', '"radius": "1.0"').encode(),
    "bool_number.json": _sub(GOOD, '"budget": 5.0', '"budget": true').encode(),
    "null_number.json": _sub(GOOD, '"budget": 5.0', '"budget": null').encode(),
    "string_coord.json": _sub(GOOD, "[3.0, 0.5]", '["3.0", 0.5]').encode(),
    "bool_coord.json": _sub(GOOD, "[3.0, 0.5]", "[true, 0.5]").encode(),
    "ragged.json": _sub(GOOD, "[3.0, 0.5]", "[3.0, 0.5, 7]").encode(),
    "pois_object.json": _sub(GOOD, '"pois": [[0.0, 0.0], [1.0, 1.0], [3.0, 0.5]]',
                             '"pois": {"x": 1}').encode(),
    "no_pois.json": _sub(GOOD, '"pois": [[0.0, 0.0], [1.0, 1.0], [3.0, 0.5]]',
                         '"pois": []').encode(),
    "negative_radius.json": _sub(GOOD, '"radius": 1.0', '"radius": -1.0').encode(),
    "ratio.json": _sub(GOOD, '"budget": 5.0', '"budget": 5e20').encode(),
    "version.json": _sub(GOOD, '"version": 1', '"version": 99').encode(),
    "version_string.json": _sub(GOOD, '"version": 1', '"version": "1"').encode(),
    "version_bool.json": _sub(GOOD, '"version": 1', '"version": true').encode(),
    "format.json": _sub(GOOD, '"tourplan.instance"', '"tourplan.nothing"').encode(),
    "format_number.json": _sub(GOOD, '"tourplan.instance"', "7").encode(),
    "unknown_field.json": _sub(GOOD, '"name"', '"colour": 1, "name"').encode(),
    "top_list.json": b"[1, 2, 3]",
    "top_string.json": b'"tourplan"',
    "top_number.json": b"42",
    "plan_bad_state.json": None,  # filled below
    "plan_nan_length.json": None,
    "plan_string_order.json": None,
    "plan_deep_route.json": None,
}


def _plan_variants():
    text = _plan_text()
    data = json.loads(text)
    d = json.loads(text)
    d["state"] = [1, 2]
    out = {"plan_bad_state.json": json.dumps(d).encode()}
    out["plan_nan_length.json"] = text.replace(f'"length": {data["state"]["length"]!r}',
                                               '"length": NaN', 1).encode()
    d = json.loads(text)
    d["state"]["order"] = [str(v) for v in d["state"]["order"]]
    out["plan_string_order.json"] = json.dumps(d).encode()
    d = json.loads(text)
    d["state"]["route"] = "[" * 3000
    out["plan_deep_route.json"] = json.dumps(d).replace('"' + "[" * 3000 + '"',
                                                        "[" * 3000 + "]" * 3000).encode()
    return out


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    d = tmp_path_factory.mktemp("corpus")
    files = {**CORPUS, **_plan_variants()}
    for name, data in files.items():
        assert data is not None, name
        (d / name).write_bytes(data)
    return d, sorted(files)


def test_corpus_is_refused_with_format_error_naming_the_file(corpus):
    d, names = corpus
    assert len(names) >= 40
    for name in names:
        with pytest.raises(tp.FormatError) as err:
            tp.load(d / name)
        assert name in str(err.value), (name, str(err.value))


@pytest.mark.parametrize("name, field", [("huge_float.json", "radius"),
                                         ("string_number.json", "radius"),
                                         ("bool_number.json", "budget"),
                                         ("huge_coord.json", "pois"),
                                         ("string_coord.json", "pois"),
                                         ("version.json", "version"),
                                         ("unknown_field.json", "colour"),
                                         ("plan_string_order.json", "order")])
def test_format_errors_name_the_field(corpus, name, field):
    d, _ = corpus
    with pytest.raises(tp.FormatError, match=field):
        tp.load(d / name)


@pytest.mark.parametrize("command", ["plan", "check", "cover", "instance"])
def test_cli_answers_the_corpus_with_one_line(corpus, capsys, command):
    d, names = corpus
    for name in names:
        code = main([command, str(d / name)])
        out, err = capsys.readouterr()
        assert code == 1, (command, name, err)
        assert err.startswith("tourplan: error: ") and err.count("\n") == 1, (command, name, err)
        assert "Traceback" not in err and str(d / name) in err, (command, name, err)


def test_cli_subprocess_never_prints_a_traceback(corpus):
    d, _ = corpus
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    # one process runs several files: each must give its own one-line error (spawned per
    # file it would cost a second of imports each)
    script = ("import sys; from tourplan.cli import run\n"
              "for f in sys.argv[1:]:\n"
              "    print(run(['plan', f]), file=sys.stdout)\n")
    picks = ["deep_list.json", "longest_int.json", "binary.json", "csv_as_json.json",
             "plan_deep_route.json", "huge_int.json"]
    proc = subprocess.run([sys.executable, "-c", script, *[str(d / p) for p in picks]],
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.stdout.split() == ["1"] * len(picks)
    lines = proc.stderr.splitlines()
    assert len(lines) == len(picks) and all(ln.startswith("tourplan: error: ") for ln in lines)
    assert "Traceback" not in proc.stderr
    # and the real entry point (supervised child process) on one of them
    proc = subprocess.run([sys.executable, "-m", "tourplan.cli", "check", str(d / "binary.json")],
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and proc.stderr.count("\n") == 1 and "not UTF-8" in proc.stderr


# ----------------------------------------------------------------------- CSV readers
@pytest.mark.parametrize("text, words", [
    (b"", "no POIs"), (b"x,y\n", "no POIs"), (b"x,y\n1,2\nfoo,bar\n", "not a number"),
    (b"1\n", "two columns"), (b"1,nan\n", "finite"), (b"1,1e400\n", "finite"),
    (b'{"pois": []}', "is JSON"), (b"\xff\xfe1,2", "not UTF-8"), (b"[1,2]", "is JSON"),
])
def test_csv_reader_refuses_bad_rows(tmp_path, text, words):
    f = tmp_path / "p.csv"
    f.write_bytes(text)
    with pytest.raises(tp.FormatError, match=words) as err:
        read_points_csv(f, what="POIs")
    assert str(f) in str(err.value)


def test_csv_reader_reads_header_comments_and_extra_columns(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("\ufeffx,y,label\n# a comment\n1,2,a\n\n3.5, -4 ,b\n")
    assert read_points_csv(f).tolist() == [[1.0, 2.0], [3.5, -4.0]]
    f.write_text("x,y\n")
    assert read_points_csv(f, allow_empty=True).shape == (0, 2)


# ----------------------------------------------------------------------- every type round-trips
def test_save_and_load_every_type(tmp_path):
    from formulations import disk_cover, tsp

    p = tp.plan(INST, tour="local-search", preset="paper")
    objs = [INST, p, p.cover, p.tour, p.energy, disk_cover.lower_bound(INST.pois, 1.0),
            tsp.lower_bound(np.vstack([INST.start, INST.pois]))]
    for k, obj in enumerate(objs):
        back = tp.load(tp.save(obj, tmp_path / f"{k}.json"))
        assert type(back) is type(obj)
        assert json.dumps(back.to_dict(), sort_keys=True) == json.dumps(obj.to_dict(),
                                                                        sort_keys=True)
    with pytest.raises(TypeError, match="cannot save"):
        tp.save(object(), tmp_path / "x.json")


CSV_CORPUS = {"empty.csv": b"", "header_only.csv": b"x,y\n", "words.csv": b"x,y\n1,2\na,b\n",
              "one_column.csv": b"1\n2\n", "nan.csv": b"1,nan\n", "huge.csv": b"1,1e400\n",
              "json.csv": GOOD.encode(), "binary.csv": bytes(range(256)),
              "latin1.csv": "x,y\n1,2\ncaf\u00e9,3\n".encode("latin-1"),
              "overflow.csv": b"1,1e200\n", "directory.csv": None}


@pytest.mark.parametrize("name", sorted(CSV_CORPUS))
@pytest.mark.parametrize("command", ["plan", "instance"])
def test_cli_answers_bad_csv_with_one_line(tmp_path, capsys, name, command):
    f = tmp_path / name
    if CSV_CORPUS[name] is None:
        f.mkdir()
    else:
        f.write_bytes(CSV_CORPUS[name])
    (tmp_path / "st.csv").write_text("x,y\n1,1\n")
    code = main([command, str(f), "--radius", "1", "--budget", "4", "--stations",
                 str(tmp_path / "st.csv")])
    err = capsys.readouterr().err
    assert code == 1, err
    assert err.startswith("tourplan: error: ") and err.count("\n") == 1 and name in err, err
    # and as the stations file (where no rows means no stations, which is valid)
    if name in ("empty.csv", "header_only.csv"):
        return
    code = main([command, str(tmp_path / "st.csv"), "--radius", "1", "--budget", "4",
                 "--stations", str(f)])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and name in err, err
