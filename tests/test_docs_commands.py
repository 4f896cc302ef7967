"""Every ``tourplan ...`` line of the ```bash blocks of README.md and docs/*.md runs as written.

The lines of one document run in order, in one temporary directory holding a
copy of ``examples/`` (so later lines see the files earlier ones wrote); each
document is one test, so that parallel test workers never split a document.  A plain command line is
split as the shell splits it (``shlex``, comments dropped) and run in this
process by ``tourplan.cli.run``, which is what the ``tourplan`` script runs
(a process per line would cost a second of imports each); a line with shell
syntax (a pipe, a redirection, ``&&``, ``$``) runs with bash and a
``tourplan`` on PATH that runs this checkout's code.  Lines whose trailing
comment says ``slow`` (``# slow``, ``# slow: 66 s``) are skipped; a trailing
``\\`` joins lines.  A line passes when it exits 0, or with the status its
trailing comment names (``# exit 3``), and prints no traceback.
"""

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def bash_commands(path: Path) -> list[str]:
    """The ``tourplan`` command lines of the ```bash blocks of ``path``."""
    out, block, pending = [], False, ""
    for line in path.read_text().splitlines():
        if line.strip().startswith("```"):
            block = line.strip() == "```bash"
            pending = ""
            continue
        if not block:
            continue
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        line, pending = pending + line, ""
        if line.strip().startswith("tourplan ") or line.strip() == "tourplan":
            out.append(line.strip())
    return out


COMMANDS = [(p.relative_to(ROOT).as_posix(), c) for p in DOCS for c in bash_commands(p)]


def test_the_docs_have_commands():
    files = {f for f, _ in COMMANDS}
    assert "README.md" in files and "docs/cli.md" in files
    assert len(COMMANDS) >= 15


def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("docs")
    for f in (ROOT / "examples").iterdir():
        shutil.copy(f, d / f.name)
    bin_ = d / ".bin"
    bin_.mkdir()
    shim = bin_ / "tourplan"
    shim.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m tourplan.cli "$@"\n')
    shim.chmod(0o755)
    env = dict(os.environ)
    env["PATH"] = f"{bin_}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env["MPLBACKEND"] = "Agg"
    return d, env


SHELL = re.compile(r"[|<>;&$`]")


FILES = sorted({f for f, _ in COMMANDS})


@pytest.mark.parametrize("where", FILES)
def test_commands_run_as_written(tmp_path_factory, monkeypatch, capsys, where):
    from tourplan.cli import run

    d, env = workdir(tmp_path_factory)
    ran = 0
    for _, command in (c for c in COMMANDS if c[0] == where):
        if re.search(r"#.*\bslow\b", command):
            continue
        want = re.search(r"#\s*exit (\d+)\s*$", command)
        want = int(want.group(1)) if want else 0
        words = shlex.split(command, comments=True)
        if SHELL.search(" ".join(words)):
            proc = subprocess.run(["bash", "-o", "pipefail", "-c", command], cwd=d, env=env,
                                  capture_output=True, text=True, timeout=120)
            code, out, err = proc.returncode, proc.stdout, proc.stderr
        else:
            assert words[0] == "tourplan"
            monkeypatch.chdir(d)
            monkeypatch.setenv("MPLBACKEND", "Agg")
            code = run(words[1:])
            out, err = capsys.readouterr()
        assert "Traceback" not in err, f"{where}: `{command}`\n{err}"
        assert code == want, f"{where}: `{command}` exited {code}\n{out[-2000:]}\n{err}"
        ran += 1
    assert ran or all(re.search(r"#.*\bslow\b", c) for f, c in COMMANDS if f == where)
