"""Reading and writing instances, plans and point files.

TSPLIB files are read by :func:`read_tsplib` (points, name, metadata; through
vrplib) and :func:`read_tsplib_tour`, from :mod:`tourplan.tsplib`.

JSON files carry a ``"format"`` key (``"tourplan.instance"``, ``"tourplan.plan"``,
``"tourplan.cover"``, ``"tourplan.tour"``, ``"tourplan.energy"``,
``"tourplan.relocate"``, ``"tourplan.bound"``) and a ``"version"``.  Each type
serialises itself (``to_dict`` / ``from_dict``); this module only dispatches
on the format, so serialisation flows one way (io -> plan -> results).
Floats are written with Python's shortest round-trip representation, so
``load(save(x))`` is exact.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FormatError
from .instance import INSTANCE_FORMAT, Instance
from .plan import PLAN_FORMAT, Plan
from .relocation import Relocation
from .results import BoundResult, CoverResult, EnergyResult, RelocateResult, TourResult
from .serial import FORMAT_VERSION, to_jsonable
from .tsplib import read_tsplib, read_tsplib_tour

__all__ = ["save", "load", "from_dict", "instance_to_dict", "instance_from_dict",
           "read_points_csv", "read_tsplib", "read_tsplib_tour", "to_jsonable", "FORMATS",
           "FORMAT_VERSION"]


def instance_to_dict(inst: Instance) -> dict:
    """The JSON form of an instance (:meth:`Instance.to_dict`)."""
    return inst.to_dict()


def instance_from_dict(data: Any, where: str = "instance") -> Instance:
    """Build an instance from its JSON form (:meth:`Instance.from_dict`)."""
    return Instance.from_dict(data, where=where)


FORMATS = {
    INSTANCE_FORMAT: Instance.from_dict,
    PLAN_FORMAT: Plan.from_dict,
    CoverResult.FORMAT: CoverResult.from_dict,
    TourResult.FORMAT: TourResult.from_dict,
    EnergyResult.FORMAT: EnergyResult.from_dict,
    RelocateResult.FORMAT: RelocateResult.from_dict,
    Relocation.FORMAT: Relocation.from_dict,
    BoundResult.FORMAT: BoundResult.from_dict,
}
"""What :func:`load` reads, by the file's ``"format"``: every type :func:`save` writes."""


def save(obj, path: str | os.PathLike) -> Path:
    """Write an :class:`Instance`, a :class:`Plan` or any result to JSON (:func:`load` reads it)."""
    path = Path(path)
    if not hasattr(obj, "to_dict"):
        raise TypeError(f"cannot save a {type(obj).__name__}; expected an Instance, a Plan or "
                        f"a result")
    data = obj.to_dict()
    if not isinstance(data, dict) or data.get("format") not in FORMATS:
        raise TypeError(f"cannot save a {type(obj).__name__}: not a tourplan type")
    path.write_text(json.dumps(to_jsonable(data), indent=1, allow_nan=False) + "\n")
    return path


def load(path: str | os.PathLike):
    """Read a file written by :func:`save`: an instance, a plan or a result.

    Raises
    ------
    FormatError
        When the file is not valid JSON (with line and column), lacks a field,
        or holds an invalid value (naming the field).
    OSError
        When the file cannot be read.
    """
    path = Path(path)
    text = path.read_text()
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(
            f"{path}: invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from exc
    return from_dict(data, where=str(path))


def from_dict(data: Any, where: str = "data"):
    """The object a JSON form describes, by its ``"format"`` (an instance when absent)."""
    if not isinstance(data, dict):
        raise FormatError(f"{where}: expected a JSON object, got {type(data).__name__}")
    fmt = data.get("format", INSTANCE_FORMAT)
    reader = FORMATS.get(fmt) if isinstance(fmt, str) else None
    if reader is None:
        raise FormatError(f"{where}: unknown format {fmt!r}; tourplan reads "
                          f"{', '.join(sorted(FORMATS))}")
    return reader(data, where=where)


def read_points_csv(path: str | os.PathLike) -> np.ndarray:
    """Read ``x, y`` rows from a CSV file (an optional header row is skipped).

    Raises
    ------
    FormatError
        Naming the file and line of the first bad row.
    """
    path = Path(path)
    rows = []
    header_allowed = True
    with path.open(newline="") as fh:
        for lineno, row in enumerate(csv.reader(fh), start=1):
            cells = [c.strip() for c in row if c.strip() != ""]
            if not cells or cells[0].startswith("#"):
                continue
            if len(cells) < 2:
                raise FormatError(f"{path}:{lineno}: expected two columns x, y, got {row!r}")
            try:
                rows.append((float(cells[0]), float(cells[1])))
            except ValueError:
                if header_allowed:
                    header_allowed = False
                    continue
                raise FormatError(f"{path}:{lineno}: not a number in {row!r}") from None
            header_allowed = False
    if not rows:
        raise FormatError(f"{path}: no points found")
    pts = np.array(rows)
    if not np.isfinite(pts).all():
        i = int(np.flatnonzero(~np.isfinite(pts).all(axis=1))[0])
        raise FormatError(f"{path}: point {i} is not finite: {tuple(pts[i])}")
    return pts
