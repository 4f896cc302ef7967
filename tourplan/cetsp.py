"""Close-enough TSP (CETSP) benchmark files: Mennell's TSPLIB-based instances.

The files (from the public repository ``waltonpcoutinho/BnB_CETSP``, folder
``BnB_CETSP/3D/``) hold one target per line, ``x y z radius demand``; the 2-D
benchmark uses ``x`` and ``y`` and drops ``z``.  The depot, which is the
tour's start, is given in a trailing comment ``//Depot: x, y, 0``; lines
starting ``//`` are comments and blank lines occur.

The radius of an instance is the file's radius times ``radius_factor``: the
literature's overlap ratios 0.02, 0.1 and 0.3 are the factors 0.1, 0.5 and
1.5 (:data:`OVERLAP_RATIOS`).  ``BEST_KNOWN.json`` gives, per instance and
factor, the shortest published tour and the proven optimum where one was
published (:func:`read_best_known`).

Without an energy limit the CETSP optimum is the optimum of tourplan's whole
problem (free service locations): a service location can be placed wherever
the tour meets a POI's disk at no extra length.  :func:`cetsp_fields`
therefore sets a budget no plan can exceed (:func:`unbinding_budget`).

References
----------
J. Mennell, "Heuristics for solving three routing problems: close-enough
traveling salesman problem, close-enough vehicle routing problem, sequence-
dependent team orienteering problem", PhD thesis, University of Maryland, 2009.
W. P. Coutinho, R. Q. do Nascimento, A. A. Pessoa, A. Subramanian, "A
branch-and-bound algorithm for the close-enough traveling salesman problem",
INFORMS J. Comput. 28(4):752-765, 2016.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import FormatError

__all__ = ["read_cetsp", "CetspFile", "cetsp_fields", "unbinding_budget",
           "read_best_known", "BestKnown", "OVERLAP_RATIOS"]

OVERLAP_RATIOS = {0.02: 0.1, 0.1: 0.5, 0.3: 1.5}
"""The literature's overlap ratio -> the ``radius_factor`` applied to the file's radius."""

_DEPOT = re.compile(r"^//\s*depot\s*:\s*(.*)$", re.IGNORECASE)


@dataclass(frozen=True)
class CetspFile:
    """The contents of one CETSP file.

    Attributes
    ----------
    targets
        ``(n, 2)`` read-only target coordinates (x, y) in file order.
    radius
        The file's radius: one number when every target has the same, else the
        read-only ``(n,)`` per-target radii (as :class:`~tourplan.instance.Instance` takes).
    depot
        ``(2,)`` read-only depot (x, y): the tour's start and end.
    name
        The file's stem.
    """

    targets: np.ndarray
    radius: float | np.ndarray
    depot: np.ndarray
    name: str


def _number(tok: str, path: Path, lineno: int, what: str) -> float:
    try:
        value = float(tok)
    except ValueError:
        raise FormatError(f"{path}:{lineno}: {what} {tok!r} is not a number") from None
    if not math.isfinite(value):
        raise FormatError(f"{path}:{lineno}: {what} {tok!r} is not finite")
    return value


def read_cetsp(path: str | os.PathLike) -> CetspFile:
    """Read a CETSP benchmark file (``x y z radius demand`` per line, ``//Depot: x, y, 0``).

    Parameters
    ----------
    path
        The file.

    Returns
    -------
    CetspFile

    Raises
    ------
    FormatError
        Naming the file and line: a target line without 5 numbers, a radius
        ``<= 0``, radii that differ between targets (per-target radii are not
        supported), a depot comment without 2 or 3 numbers or given twice; and
        naming the file: no targets, no depot.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise FormatError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    targets: list[tuple[float, float]] = []
    radii: list[float] = []
    depot: tuple[float, float] | None = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("//"):
            m = _DEPOT.match(line)
            if m is None:
                continue
            if depot is not None:
                raise FormatError(f"{path}:{lineno}: a second depot comment")
            toks = [t for t in re.split(r"[,\s]+", m.group(1).strip()) if t]
            if len(toks) not in (2, 3):
                raise FormatError(f"{path}:{lineno}: the depot needs 'x, y, z' (got "
                                  f"{m.group(1).strip()!r:.60})")
            depot = (_number(toks[0], path, lineno, "depot x"),
                     _number(toks[1], path, lineno, "depot y"))
            continue
        toks = line.split()
        if len(toks) != 5:
            raise FormatError(f"{path}:{lineno}: a target line is 'x y z radius demand', "
                              f"got {len(toks)} field(s): {line!r:.60}")
        x = _number(toks[0], path, lineno, "x")
        y = _number(toks[1], path, lineno, "y")
        _number(toks[2], path, lineno, "z")
        r = _number(toks[3], path, lineno, "radius")
        _number(toks[4], path, lineno, "demand")
        if r <= 0:
            raise FormatError(f"{path}:{lineno}: radius {toks[3]!r} must be > 0")
        radii.append(r)
        targets.append((x, y))
    if not targets:
        raise FormatError(f"{path}: no target lines ('x y z radius demand')")
    if depot is None:
        raise FormatError(f"{path}: no depot comment ('//Depot: x, y, 0')")
    pts = np.array(targets, dtype=float)
    pts.setflags(write=False)
    dep = np.array(depot, dtype=float)
    dep.setflags(write=False)
    r_all = np.array(radii, dtype=float)
    if (r_all == r_all[0]).all():
        radius: float | np.ndarray = float(r_all[0])
    else:
        radius = r_all
        radius.setflags(write=False)
    return CetspFile(targets=pts, radius=radius, depot=dep, name=path.stem)


def unbinding_budget(points: np.ndarray, start: np.ndarray, radius: float) -> float:
    """A budget ``B`` that no plan with at most ``n`` service locations can exceed.

    Every service location lies within ``radius`` of a POI, so inside the POIs'
    and start's bounding box grown by ``radius``; each of the at most ``n + 1``
    legs of a closed tour through ``n`` locations and the start is at most that
    box's diagonal ``D``.  ``B = 2 (n + 1) D`` is therefore never reached, and
    the energy limit never binds (the leg and battery models without stations
    accept any such tour).
    """
    allpts = np.vstack([points, np.reshape(start, (1, 2))])
    grow = float(np.max(radius))  # per-POI radii: the largest
    lo, hi = allpts.min(axis=0) - grow, allpts.max(axis=0) + grow
    diag = float(np.hypot(*(hi - lo)))
    return 2.0 * (len(points) + 1) * diag


def cetsp_fields(path: str | os.PathLike, radius_factor: float = 1.0,
                 budget: float | None = None, *, name: str | None = None) -> dict:
    """The fields of a :class:`~tourplan.instance.Instance` from a CETSP file.

    :meth:`Instance.from_cetsp <tourplan.instance.Instance.from_cetsp>` builds the
    instance from them (this module does not import :mod:`tourplan.instance`).

    Parameters
    ----------
    path
        The file (:func:`read_cetsp`).
    radius_factor
        The radius is the file's radius times this factor (> 0); 0.1, 0.5 and
        1.5 are the overlap ratios 0.02, 0.1 and 0.3 (:data:`OVERLAP_RATIOS`).
    budget
        The budget ``B``; default :func:`unbinding_budget`, so the energy limit
        never binds and the plan's length is comparable with the published
        CETSP tours.
    name
        The instance's name (default ``"cetsp <stem> rf=<factor>"``).

    Returns
    -------
    dict
        ``pois`` (the targets), ``radius``, ``budget``, ``start`` (the depot),
        ``name``; no stations.

    Raises
    ------
    ValueError
        For a ``radius_factor`` that is not a finite number > 0.
    FormatError
        For a malformed file (:func:`read_cetsp`).
    """
    if isinstance(radius_factor, bool) or not isinstance(radius_factor, (int, float)) \
            or not (math.isfinite(radius_factor) and radius_factor > 0):
        raise ValueError(f"radius_factor must be a finite number > 0, got {radius_factor!r}")
    f = read_cetsp(path)
    radius = f.radius * float(radius_factor)  # per-target radii scale alike
    if budget is None:
        budget = unbinding_budget(f.targets, f.depot, radius)
    label = f"cetsp {f.name} rf={radius_factor:g}" if name is None else name
    return {"pois": f.targets, "radius": radius, "budget": budget, "start": f.depot,
            "name": label}


@dataclass(frozen=True)
class BestKnown:
    """One entry of ``BEST_KNOWN.json``: an instance file at one radius factor."""

    key: str
    file: str
    radius_factor: float
    targets: int
    best_known: float
    proven_optimum: float | None
    best_known_by: str = ""


def read_best_known(path: str | os.PathLike) -> list[BestKnown]:
    """Read ``BEST_KNOWN.json`` (``{"instances": {key: {file, radius_factor, ...}}}``).

    Raises
    ------
    FormatError
        Naming the file and the key: not JSON, no ``instances`` object, a
        missing field, a value of the wrong type.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(f"{path}: not a JSON file ({exc})") from None
    inst = data.get("instances") if isinstance(data, dict) else None
    if not isinstance(inst, dict):
        raise FormatError(f"{path}: no 'instances' object")
    out = []
    for key, rec in inst.items():
        if not isinstance(rec, dict):
            raise FormatError(f"{path}: instances[{key!r}] is not an object")
        missing = [f for f in ("file", "radius_factor", "targets", "best_known") if f not in rec]
        if missing:
            raise FormatError(f"{path}: instances[{key!r}] misses {', '.join(missing)}")

        def num(field, optional=False, rec=rec, key=key):
            v = rec.get(field)
            if v is None and optional:
                return None
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise FormatError(f"{path}: instances[{key!r}].{field} must be a number > 0, "
                                  f"got {v!r:.60}")
            return float(v)

        if not isinstance(rec["file"], str):
            raise FormatError(f"{path}: instances[{key!r}].file must be a string")
        out.append(BestKnown(key=str(key), file=rec["file"], radius_factor=num("radius_factor"),
                             targets=int(num("targets")), best_known=num("best_known"),
                             proven_optimum=num("proven_optimum", optional=True),
                             best_known_by=str(rec.get("best_known_by", ""))))
    return out
