"""A sweep's output folder: its lock, its ``sweep.json``, and the tasks it already holds.

A sweep writes to its ``out`` folder ``sweep.json`` (its settings),
``runs.csv`` (the rows) and ``runs.done`` (one line per finished task), and
holds ``sweep.lock`` while it runs:

- **The lock** (:class:`SweepLock`) is an owner file, ``sweep.lock``, holding
  the pid, the host and the start time of the sweep that runs there.  A
  second sweep into the same folder is refused (it does not wait) with an
  error naming the folder and the owner.  A lock whose pid no longer runs
  on this host (the sweep was killed) is taken over with a warning; a lock
  of another host cannot be checked and is refused: delete the file once
  that sweep is known to have stopped.  :func:`~tourplan.report.render`
  takes the lock too while it rewrites ``runs.csv``.
- **sweep.json** must be a JSON object with every setting of the sweep, of
  the right types; anything else is a :class:`~tourplan.errors.FormatError`
  naming the file.  Other settings than the new sweep's are refused.
- **runs.csv** that is not a runs.csv (other columns, non-numbers where
  numbers belong, not text) is a FormatError naming the file and line; a last
  line cut short by an interruption is dropped.  Every row read back passes
  :func:`~tourplan.report.rows.row_problems` and
  :func:`~tourplan.report.rows.bound_problems`; a task with a row that fails
  them is run again (with a warning saying which and why).
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import socket
import uuid
import warnings
from pathlib import Path

from ..errors import FormatError, TourplanError
from .rows import Row, bound_problems, read_rows, row_problems

__all__ = ["SweepLock", "LOCK_NAME", "read_config", "load_done"]

LOCK_NAME = "sweep.lock"


# --------------------------------------------------------------------------- lock
def _alive(pid: int) -> bool:
    """True when process ``pid`` exists on this host (a process of another user counts)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except (OverflowError, OSError):
        return False
    return True


@contextlib.contextmanager
def _guard(folder: Path):
    """Serialise lock decisions of the processes of this host (flock on the folder itself)."""
    try:
        import fcntl
    except ImportError:  # not POSIX: the owner file alone
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:  # a file system without flock (some network mounts)
            pass
        yield
    finally:
        os.close(fd)  # releases the flock


def _describe(owner: dict) -> str:
    return (f"pid {owner.get('pid')!r} on {owner.get('host')!r}, started "
            f"{owner.get('started')!r}")


class SweepLock:
    """The owner file ``sweep.lock`` of a sweep folder, held while a sweep writes there.

    Use as a context manager.  See the module docstring for the rules.

    Raises
    ------
    TourplanError
        On entry, when another live sweep holds the folder (naming the folder,
        the owner's pid, host and start time, and the lock file).
    """

    def __init__(self, folder):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self._token = None

    def __enter__(self) -> SweepLock:
        token = uuid.uuid4().hex
        owner = {"pid": os.getpid(), "host": socket.gethostname(),
                 "started": datetime.datetime.now(datetime.UTC).isoformat(
                     timespec="seconds"), "token": token}
        with _guard(self.folder):
            old = self._read()
            if old is not None:
                self._refuse_or_warn(old, owner["host"])
            tmp = self.path.with_name(f"{LOCK_NAME}.{token}.tmp")
            tmp.write_text(json.dumps(owner) + "\n")
            os.replace(tmp, self.path)
        self._token = token
        return self

    def __exit__(self, *exc) -> None:
        with _guard(self.folder):
            now = self._read()
            if isinstance(now, dict) and now.get("token") == self._token:
                self.path.unlink(missing_ok=True)

    def _read(self):
        """The owner in the lock file: a dict, ``"unreadable"``, or None when there is none."""
        try:
            data = json.loads(self.path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError):
            return "unreadable"
        return data if isinstance(data, dict) else "unreadable"

    def _refuse_or_warn(self, old, host: str) -> None:
        if old == "unreadable":
            warnings.warn(f"{self.path}: unreadable lock file replaced (no sweep can be told "
                          f"from it)", stacklevel=4)
            return
        pid = old.get("pid")
        same_host = old.get("host") == host
        if same_host and isinstance(pid, int) and not isinstance(pid, bool) and not _alive(pid):
            warnings.warn(f"{self.path}: taking over the lock of a sweep that no longer runs "
                          f"({_describe(old)})", stacklevel=4)
            return
        where = "" if same_host else (" (on another host, so this one cannot tell whether it "
                                      "still runs)")
        raise TourplanError(f"{self.folder}: another sweep is writing to this folder "
                            f"({_describe(old)}){where}; wait for it to end or use another "
                            f"--out; if it no longer runs, delete {self.path}")


# --------------------------------------------------------------------------- sweep.json
def _json_type(value) -> str:
    if value is None or isinstance(value, (int, float)) and not isinstance(value, bool):
        return "a number or null"
    if isinstance(value, bool):
        return "true or false"
    if isinstance(value, list):
        return "a list of strings"
    return type(value).__name__


def _fits(value, like) -> bool:
    kind = _json_type(like)
    if kind == "a number or null":
        return value is None or isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind == "true or false":
        return isinstance(value, bool)
    if kind == "a list of strings":
        return isinstance(value, list) and all(isinstance(v, str) for v in value)
    return isinstance(value, type(like))


def read_config(path: Path, like: dict) -> dict:
    """The settings in a ``sweep.json``, checked to have the keys and types of ``like``.

    Raises
    ------
    FormatError
        Naming the file: not JSON, not a JSON object, a missing or unknown
        key, a value of the wrong type.
    """
    from ..io import read_json

    data = read_json(path)
    if not isinstance(data, dict):
        raise FormatError(f"{path}: not a sweep.json of tourplan.report (a JSON object of "
                          f"settings expected, got a {type(data).__name__})")
    missing = [k for k in like if k not in data]
    unknown = [k for k in data if k not in like]
    if missing or unknown:
        what = "; ".join(part for part in (
            f"missing key(s) {', '.join(missing)}" if missing else "",
            f"unknown key(s) {', '.join(map(str, unknown))}" if unknown else "") if part)
        raise FormatError(f"{path}: not a sweep.json of this tourplan.report ({what})")
    for k, v in like.items():
        if not _fits(data[k], v):
            raise FormatError(f"{path}: {k} must be {_json_type(v)}, got {data[k]!r}"[:300])
    return data


# --------------------------------------------------------------------------- runs.csv
def _done_counts(path: Path) -> dict[tuple, int]:
    """Rows per finished task, from ``runs.done`` (lines cut short are skipped)."""
    from ..io import _read_text

    counts: dict[tuple, int] = {}
    if not path.exists():
        return counts
    for line in _read_text(path, "runs.done is UTF-8 JSON lines").splitlines():
        try:
            rec = json.loads(line)
            counts[tuple(rec["key"])] = int(rec["rows"])
        except (ValueError, KeyError, TypeError):
            continue  # a line cut short by the interruption
    return counts


def load_done(out: Path, cfg: dict, specs: dict, methods: set
              ) -> tuple[dict[tuple, list[Row]], list[str]]:
    """The tasks an earlier sweep in ``out`` completed, and why others are run again.

    Parameters
    ----------
    out
        The folder.
    cfg
        The new sweep's settings (refused when ``sweep.json`` holds others).
    specs
        ``{task key: InstanceSpec}`` of the new sweep (a row of one of its tasks
        must name the same ``n`` and seed).
    methods
        The ``(stage, kind, method)`` triples the settings run.

    Returns
    -------
    done, rejected
        Task key -> its rows, for every task all of whose rows made it to disk
        and pass the row checks; and one line per task that did not pass
        (its rows are dropped, so a task of the new sweep runs again).

    Raises
    ------
    FormatError
        For a corrupt ``sweep.json`` or ``runs.csv`` (naming the file).
    TourplanError
        When ``sweep.json`` holds other settings.
    """
    csv_path, cfg_path = out / "runs.csv", out / "sweep.json"
    if cfg_path.exists():
        old = read_config(cfg_path, cfg)
        diff = [k for k in cfg if k != "stages" and old[k] != cfg[k]]
        if diff:
            raise TourplanError(f"{out}: holds a sweep with other settings ({', '.join(diff)}); "
                                f"use a new --out directory")
    if not csv_path.exists():
        return {}, []
    counts = _done_counts(out / "runs.done")
    by_key: dict[tuple, list[Row]] = {}
    for r in read_rows(csv_path, interrupted=True):
        by_key.setdefault(r.key, []).append(r)
    done, rejected = {}, []
    for key, rows in by_key.items():
        if counts.get(key) != len(rows):
            continue  # not all of its rows made it to disk: it runs again anyway
        why = _task_problems(rows, specs.get(key), methods)
        if not why:
            done[key] = rows
        elif key in specs:
            rejected.append(f"run again, a row fails its checks: {' / '.join(key)}: {why}")
        else:
            rejected.append(f"dropped (a task of an earlier sweep, not of this one), a row fails "
                            f"its checks: {' / '.join(key)}: {why}")
    return done, rejected


def _task_problems(rows: list[Row], spec, methods: set) -> str:
    """The first problem of a task's rows read back ('' when they pass)."""
    for r in rows:
        p = row_problems(r, methods)
        if spec is not None and (r.n, r.seed) != (spec.n, spec.seed):
            p.append(f"n, seed {r.n}, {r.seed} (the instance has {spec.n}, {spec.seed})")
        if p:
            return f"{r.kind} {r.method!r}: {p[0]}"
    seen = set()
    for r in rows:
        if (r.model, r.method) in seen:
            return f"{r.kind} {r.method!r} appears twice"
        seen.add((r.model, r.method))
    bad = bound_problems(rows)
    if bad:
        i = min(bad)
        return f"{rows[i].kind} {rows[i].method!r}: {bad[i]}"
    return ""
