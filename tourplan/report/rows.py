"""The rows of a gap sweep: the :class:`Row` record, ``runs.csv``, and the checks every row passes.

A row's numbers come from a result that passed its stage contract (see
:mod:`tourplan.report.sweeps`).  The same rules are applied again, here and
only here, to every row a resumed sweep reads back from ``runs.csv``
(:func:`row_problems`, :func:`bound_problems`): a row edited or damaged on
disk (a cost of ``nan`` or ``-inf``, a status ``bogus``, a bound above a
cost) fails them, and its task is run again instead of being reported.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import FormatError
from ..models import MODELS
from ..registry import BOUND_TOL
from ..results import Status

__all__ = ["Row", "FIELDS", "STAGES", "DEFAULT_STAGES", "KINDS", "STATUSES", "write_rows",
           "read_rows", "row_problems", "bound_problems", "with_ratios"]

STAGES = ("cover", "tour", "energy", "plan")
"""Every stage a row may belong to; ``"plan"`` rows are whole plans (presets, exact mode)."""
DEFAULT_STAGES = ("cover", "tour", "energy")
"""The stages a sweep runs unless told (the ``"plan"`` stage runs whole pipelines: opt in)."""
MODEL_STAGES = ("energy", "plan")
"""Stages whose rows carry an energy model."""
KINDS = ("heuristic", "exact", "bound")
STATUSES = (*(s.value for s in Status), "error")
"""Every value a row's ``status`` may hold: a :class:`~tourplan.results.Status` value, or
``"error"`` for a call that raised (or whose result failed its checks)."""
_SOLVED = frozenset(s.value for s in Status if s.has_solution)


@dataclass
class Row:
    """One run: a method of one stage on one instance.

    Attributes
    ----------
    family, instance, n, seed
        Which instance (``instance`` is its generator label or file path).
    stage
        ``"cover"``, ``"tour"`` or ``"energy"``.
    model
        The energy model (``"leg"``, ``"battery"``) on the energy stage, else
        ``""`` (also on an energy row whose method raised and declares no model).
    method
        The method's name; energy heuristics are ``"<tour method>+<energy method>"``.
    kind
        ``"heuristic"``, ``"exact"`` or ``"bound"`` (a lower bound alone, no cost).
    cost, bound
        The result's cost and proven bound (None where there is none).
    status
        The :class:`~tourplan.results.Status` value, or ``"error"``.
    runtime
        Wall-clock seconds of the method (as the stage contract timed it).
    ratio
        ``cost`` over the best proven reference of its (instance, stage, model);
        None where there is no cost or no reference.
    locations
        Number of service locations the stage worked on (cover: the cost).
    note
        Why a run has no result, or which check its result failed.
    duration
        Mission seconds (flight, service, charging) of an energy row of a model
        with time (the time model, named by its spec), else None.
    """

    family: str
    instance: str
    n: int
    seed: int
    stage: str
    model: str
    method: str
    kind: str
    cost: float | None
    bound: float | None
    status: str
    runtime: float
    ratio: float | None = None
    locations: int | None = None
    note: str = ""
    duration: float | None = None

    @property
    def key(self) -> tuple:
        """The task this row belongs to: (family, instance, stage)."""
        return (self.family, self.instance, self.stage)


FIELDS = tuple(f.name for f in dataclasses.fields(Row))
_INT_FIELDS = {"n", "seed", "locations"}
_FLOAT_FIELDS = {"cost", "bound", "runtime", "ratio", "duration"}
_LEGACY_FIELDS = FIELDS[:-1]
"""The columns of a runs.csv written before rows had a duration (read with none)."""


# ------------------------------------------------------------------------- CSV
def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write_rows(rows, path, *, mode: str = "w") -> None:
    """Write rows to a CSV with a header (``mode="a"`` appends, header only if new)."""
    path = Path(path)
    new = mode == "w" or not path.exists() or path.stat().st_size == 0
    with path.open(mode, newline="") as fh:
        w = csv.writer(fh)
        if new:
            w.writerow(FIELDS)
        w.writerows([_cell(getattr(r, f)) for f in FIELDS] for r in rows)
        fh.flush()


def _parse(rec: dict) -> Row:
    vals = {}
    for f in FIELDS:
        s = rec[f]
        try:
            if f in _INT_FIELDS:
                vals[f] = int(s) if s != "" else None
            elif f in _FLOAT_FIELDS:
                vals[f] = float(s) if s != "" else None
            else:
                vals[f] = s
        except ValueError:
            raise ValueError(f"{f} {s!r} is not a number") from None
    for f in ("n", "seed", "runtime"):
        if vals[f] is None:
            raise ValueError(f"{f} is empty")
    return Row(**vals)


def read_rows(path, *, strict: bool = True, interrupted: bool = False) -> list[Row]:
    """Read a ``runs.csv``.

    Parameters
    ----------
    path
        The file.
    strict
        When False, rows that do not parse are skipped instead of raising.
    interrupted
        The file may end with a line an interrupted sweep cut short: a last
        line without its newline is dropped (its task is not complete anyway).

    Raises
    ------
    FormatError
        Naming the file: not UTF-8 text, not CSV, a wrong header (other column
        names), or (strict) the line of the first row that does not parse
        (a wrong number of fields, a non-number where a number belongs).
    """
    from ..io import _read_text

    path = Path(path)
    text = _read_text(path, "a runs.csv is UTF-8 CSV")
    if interrupted and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = []
    try:
        reader = csv.reader(io.StringIO(text, newline=""))
        header = next(reader, None)
        if header is None:
            return rows
        legacy = tuple(header) == _LEGACY_FIELDS
        if tuple(header) != FIELDS and not legacy:
            raise FormatError(f"{path}: not a runs.csv of tourplan.report (its columns are "
                              f"{', '.join(header)[:200]}; expected {', '.join(FIELDS)})")
        for cells in reader:
            if legacy and len(cells) == len(_LEGACY_FIELDS):
                cells = [*cells, ""]
            try:
                if len(cells) != len(FIELDS):
                    raise ValueError(f"{len(cells)} fields, expected {len(FIELDS)}")
                rows.append(_parse(dict(zip(FIELDS, cells, strict=True))))
            except ValueError as exc:
                if strict:
                    raise FormatError(f"{path}:{reader.line_num}: bad row ({exc})") from None
    except csv.Error as exc:
        raise FormatError(f"{path}: not a CSV file ({exc})") from None
    return rows


# ------------------------------------------------------------------------- checks
def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _above(bound: float, cost: float) -> bool:
    """``bound > cost`` beyond the stage contract's slack (:data:`~tourplan.registry.BOUND_TOL`)."""
    return bound > cost + BOUND_TOL * max(1.0, abs(cost))


def row_problems(r: Row, methods: set | None = None) -> list[str]:
    """What is wrong with one row (empty when nothing): the rules every reported row obeys.

    Parameters
    ----------
    r
        The row.
    methods
        The ``(stage, kind, method)`` triples the sweep's settings run (None:
        any name).

    The rules: stage, kind and status are known values (``status`` a
    :class:`~tourplan.results.Status` value or ``"error"``); the model is a
    known energy model on the energy stage (or ``""`` on a row without a
    solution) and ``""`` elsewhere; the method is one the settings run; a row
    whose status has a solution has a finite cost ``>= 0``, any other row no
    cost; a bound row has a finite bound when its status says one was proven;
    every bound is finite and at most the row's cost; runtime, ``n`` and
    ``locations`` are in range.
    """
    p = []
    if r.stage not in STAGES:
        p.append(f"stage {r.stage!r} is not one of {', '.join(STAGES)}")
    if r.kind not in KINDS:
        p.append(f"kind {r.kind!r} is not one of {', '.join(KINDS)}")
    if r.status not in STATUSES:
        p.append(f"status {r.status!r} is not one of {', '.join(STATUSES)}")
    if r.stage in MODEL_STAGES:
        if r.model not in MODELS and not (r.model == "" and r.cost is None):
            p.append(f"model {r.model!r} is not one of {', '.join(MODELS)}")
    elif r.model != "":
        p.append(f"model {r.model!r} on the {r.stage} stage (only energy rows have a model)")
    if methods is not None and (r.stage, r.kind, r.method) not in methods:
        p.append(f"{r.kind} method {r.method!r} is not one this sweep runs on the {r.stage} "
                 f"stage")
    solved = r.status in _SOLVED
    if r.kind == "bound":
        if r.cost is not None:
            p.append(f"a bound row has cost {r.cost!r}")
        if solved and r.bound is None:
            p.append(f"a bound row with status {r.status!r} has no bound")
    elif solved:
        if not _finite(r.cost) or r.cost < 0:
            p.append(f"cost {r.cost!r} with status {r.status!r} (a finite cost >= 0 expected)")
    elif r.cost is not None:
        p.append(f"cost {r.cost!r} with status {r.status!r}, which has no solution")
    if r.bound is not None:
        if not _finite(r.bound):
            p.append(f"bound {r.bound!r} (a bound is a finite number)")
        elif _finite(r.cost) and _above(r.bound, r.cost):
            p.append(f"bound {r.bound!r} above its cost {r.cost!r}")
    if not _finite(r.runtime) or r.runtime < 0:
        p.append(f"runtime {r.runtime!r} (a finite number of seconds >= 0 expected)")
    if r.n < 1:
        p.append(f"n {r.n!r} (>= 1 expected)")
    if r.locations is not None and r.locations < 0:
        p.append(f"locations {r.locations!r} (>= 0 expected)")
    if r.ratio is not None and not _finite(r.ratio):
        p.append(f"ratio {r.ratio!r}")
    if r.duration is not None:
        timed = r.stage == "energy" and r.model in MODELS and MODELS.get(r.model).timed
        if not timed:
            p.append(f"duration {r.duration!r} on a row of no model with time")
        elif not _finite(r.duration) or r.duration < 0 or not solved:
            p.append(f"duration {r.duration!r} with status {r.status!r} (a finite duration "
                     f">= 0 of a solution expected)")
    return p


def bound_problems(rows: list[Row]) -> dict[int, str]:
    """Bounds that exceed a checked solution of the same task: ``{row index: why}``.

    Every cost in ``rows`` is the length (or size) of a solution its stage
    contract verified, so it is an upper bound on the optimum of its (stage,
    model); a bound of an exact model or a bound row above any of them is
    wrong.  (A heuristic's own bound is about its fixed input, such as one
    tour order, and is not compared.)
    """
    best: dict[tuple, Row] = {}
    for r in rows:
        if r.cost is not None and _finite(r.cost):
            k = (r.stage, r.model)
            if k not in best or r.cost < best[k].cost:
                best[k] = r
    out = {}
    for i, r in enumerate(rows):
        b = best.get((r.stage, r.model))
        if r.kind in ("exact", "bound") and _finite(r.bound) and b is not None \
                and _above(r.bound, b.cost):
            out[i] = (f"bound {r.bound!r} above the cost {b.cost!r} of the checked solution "
                      f"of {b.method!r}")
    return out


def with_ratios(rows: list[Row]) -> list[Row]:
    """Fill ``ratio`` from the best proven lower bound of each (stage, model) group.

    The rows are one task's (one instance and stage), already checked by
    :func:`bound_problems`, so no cost is below the reference; a ratio is
    recomputed from the numbers, never read back.
    """
    ref: dict[tuple, float] = {}
    for r in rows:
        if r.kind in ("exact", "bound") and _finite(r.bound):
            k = (r.stage, r.model)
            ref[k] = max(ref.get(k, -math.inf), r.bound)
    for r in rows:
        b = ref.get((r.stage, r.model))
        r.ratio = r.cost / b if r.cost is not None and b is not None and b > 0 else None
    return rows
