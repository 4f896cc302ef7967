"""Issue 19, item 6: progress lines on stderr (a terminal only, never with --quiet) and the
command's wall time.  No timing assertion: only what is written, and where."""

from __future__ import annotations

import io
import sys

import pytest

import tourplan as tp
from tourplan import progress
from tourplan.cli import main


class FakeTTY(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture(autouse=True)
def _reset():
    yield
    progress.configure()  # back to: on a terminal only, sys.stderr


@pytest.fixture(scope="module")
def inst_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("progress") / "inst.json"
    tp.save(tp.Instance.paper(n=120, seed=2), path)
    return path


PLAN = ["--cover", "fastcover+", "--tour", "nearest-neighbour", "--energy", "leg"]


def test_each_stage_says_what_it_does():
    out = io.StringIO()
    progress.configure(enabled=True, stream=out)
    tp.plan(tp.Instance.paper(n=100, seed=1), cover="fastcover+", tour="nearest-neighbour",
            energy="leg")
    lines = out.getvalue().splitlines()
    assert all(ln.startswith("tourplan: [") for ln in lines)
    for stage, what in (("cover", "fastcover+ on 100 POIs"), ("tour", "nearest-neighbour on"),
                        ("energy", "leg on")):
        assert any(f"{stage}: {what}" in ln and ln.endswith("...") for ln in lines)
        assert any(ln.startswith("tourplan: [") and f"] {stage}: " in ln and "done in" in ln
                   for ln in lines)


def test_a_failing_step_says_so():
    out = io.StringIO()
    progress.configure(enabled=True, stream=out)
    with pytest.raises(KeyError), progress.step("reading"):
        raise KeyError("x")
    assert "reading: failed after" in out.getvalue()


def test_quiet_when_stderr_is_not_a_terminal(inst_file, tmp_path, capsys):
    progress.configure()
    assert main(["plan", str(inst_file), *PLAN, "--out", str(tmp_path / "p.json")]) == 0
    captured = capsys.readouterr()
    assert "tourplan: [" not in captured.err and "tourplan: [" not in captured.out


def test_lines_on_a_terminal_and_none_with_quiet(inst_file, tmp_path, monkeypatch):
    tty = FakeTTY()
    monkeypatch.setattr(sys, "stderr", tty)
    out = tmp_path / "p.json"
    assert main(["plan", str(inst_file), *PLAN, "--out", str(out)]) == 0
    text = tty.getvalue()
    for what in (f"loading {inst_file}", "cover: fastcover+", "tour: nearest-neighbour",
                 "energy: leg", f"saving {out}"):
        assert what in text, what
    tty.seek(0)
    tty.truncate()
    assert main(["plan", str(inst_file), *PLAN, "--out", str(out), "--quiet"]) == 0
    assert tty.getvalue() == ""


def test_plan_prints_the_wall_time_of_the_command(inst_file, tmp_path, capsys):
    assert main(["plan", str(inst_file), *PLAN, "--out", str(tmp_path / "p.json")]) == 0
    lines = capsys.readouterr().out.splitlines()
    wall = [ln for ln in lines if ln.startswith("wall time of the command: ")]
    assert len(wall) == 1 and lines[-1] == wall[0]  # after writing the file
    assert float(wall[0].split(": ")[1].split(" s")[0]) >= 0


def test_configure_checks_its_argument():
    with pytest.raises(TypeError, match="enabled must be True, False or None"):
        progress.configure(enabled="yes")
