"""Reading and writing instances, plans and point files.

TSPLIB files are read by :func:`read_tsplib` (points, name, metadata; through
vrplib) and :func:`read_tsplib_tour`, from :mod:`tourplan.tsplib`.

JSON files carry a ``"format"`` key (``"tourplan.instance"``, ``"tourplan.plan"``,
``"tourplan.cover"``) and a ``"version"``.  Floats are written with Python's
shortest round-trip representation, so ``load(save(x))`` is exact.
"""

from __future__ import annotations

import csv
import enum
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FormatError
from .instance import Instance
from .tsplib import read_tsplib, read_tsplib_tour

__all__ = ["save", "load", "instance_to_dict", "instance_from_dict", "read_points_csv",
           "read_tsplib", "read_tsplib_tour", "to_jsonable"]

FORMAT_VERSION = 1
INSTANCE_FORMAT = "tourplan.instance"


def to_jsonable(obj: Any) -> Any:
    """Convert numpy arrays, scalars, enums and tuples into plain JSON values."""
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, enum.Enum):
        return obj.value
    return obj


def instance_to_dict(inst: Instance) -> dict:
    """The JSON form of an instance."""
    return {
        "format": INSTANCE_FORMAT,
        "version": FORMAT_VERSION,
        "name": inst.name,
        "radius": inst.radius,
        "budget": inst.budget,
        "start": inst.start.tolist(),
        "pois": inst.pois.tolist(),
        "stations": inst.stations.tolist(),
        "reserve": inst.reserve,
        "depot_charges": inst.depot_charges,
    }


def instance_from_dict(data: Any, where: str = "instance") -> Instance:
    """Build an instance from its JSON form, with errors that say what and where."""
    if not isinstance(data, dict):
        raise FormatError(f"{where}: expected a JSON object, got {type(data).__name__}")
    fmt = data.get("format", INSTANCE_FORMAT)
    if fmt != INSTANCE_FORMAT:
        raise FormatError(f"{where}: 'format' is {fmt!r}, expected {INSTANCE_FORMAT!r}")
    missing = [key for key in ("pois", "radius", "budget") if key not in data]
    if missing:
        raise FormatError(f"{where}: missing field(s) {', '.join(map(repr, missing))}")
    known = {"format", "version", "name", "radius", "budget", "start", "pois", "stations",
             "reserve", "depot_charges"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise FormatError(f"{where}: unknown field(s) {', '.join(map(repr, unknown))}")
    kwargs = {key: data[key] for key in ("pois", "radius", "budget", "stations", "start", "name",
                                         "reserve", "depot_charges") if key in data}
    for key in ("pois", "stations"):
        if key in kwargs and kwargs[key] == []:
            kwargs[key] = np.empty((0, 2))
    try:
        return Instance(**kwargs)
    except ValueError as exc:
        raise FormatError(f"{where}: {exc}") from exc


def save(obj, path: str | os.PathLike) -> Path:
    """Write an :class:`Instance`, a ``Plan`` or a result with ``to_dict()`` to JSON."""
    path = Path(path)
    if isinstance(obj, Instance):
        data = instance_to_dict(obj)
    elif hasattr(obj, "to_dict"):
        data = obj.to_dict()
    else:
        raise TypeError(f"cannot save a {type(obj).__name__}; expected an Instance or a Plan")
    path.write_text(json.dumps(to_jsonable(data), indent=1) + "\n")
    return path


def load(path: str | os.PathLike):
    """Read a file written by :func:`save` (an instance or a plan).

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
    fmt = data.get("format", INSTANCE_FORMAT) if isinstance(data, dict) else None
    if fmt == "tourplan.plan":
        from .plan import Plan

        return Plan.from_dict(data, where=str(path))
    return instance_from_dict(data, where=str(path))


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
