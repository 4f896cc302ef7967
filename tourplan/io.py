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

Large files
-----------
An object whose arrays hold :data:`BINARY_THRESHOLD` numbers or more (a site
of about 10,000 POIs: its JSON takes a second to write) is saved as a small
JSON header beside a binary sidecar: ``plan.json`` holds every field but the arrays, each written
``{"$array": "a3"}``, and a ``"$arrays"`` entry naming ``plan.json.npz``, the
numpy archive holding them (``numpy.savez``, uncompressed, read with
``allow_pickle=False``) and a random token both files carry, so a sidecar of
another save is refused.  A path ending in ``.npz`` is one binary file: the
same archive with the JSON header as its member ``__header__``.  Smaller
objects are written as plain JSON, byte for byte as before.  :func:`load`
reads all three, by the file's content, and checks the arrays as it checks
JSON lists (dtype integer or float, finite, the shapes each type expects).
"""

from __future__ import annotations

import csv
import io
import json
import os
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import geo
from .checks import booleans_among_numbers
from .errors import FormatError
from .instance import INSTANCE_FORMAT, Instance
from .plan import PLAN_FORMAT, Plan
from .progress import step
from .relocation import Relocation
from .results import BoundResult, CoverResult, EnergyResult, RelocateResult, TourResult
from .serial import (
    ARRAY_KEY,
    FORMAT_VERSION,
    ArraySink,
    check_header,
    json_chunks,
    number,
    to_jsonable,
)
from .tsplib import read_tsplib, read_tsplib_tour

__all__ = ["save", "load", "from_dict", "instance_from_dict",
           "read_points_csv", "read_points_table", "PointsTable", "read_json", "export_route",
           "read_route_csv", "route_rows",
           "read_tsplib", "read_tsplib_tour", "to_jsonable", "FORMATS",
           "FORMAT_VERSION", "BINARY_THRESHOLD", "sidecar_path"]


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


BINARY_THRESHOLD = 50_000
"""Objects whose arrays hold at least this many numbers (25,000 points) are saved as a JSON
header and a binary sidecar ``<file>.npz`` (see the module's "Large files"); below it, plain
JSON.  ``save(..., binary=True/False)`` decides instead."""

ARRAYS_META = "$arrays"
"""The header entry of a file with a binary part: ``{"file": sidecar name, "token": hex}``."""

HEADER_MEMBER = "__header__"
TOKEN_MEMBER = "__token__"
_ZIP_MAGIC = b"PK\x03\x04"


def sidecar_path(path: str | os.PathLike) -> Path:
    """Where :func:`save` puts the arrays of a large ``path``: ``path`` + ``.npz``."""
    path = Path(path)
    return path.with_name(path.name + ".npz")


def save(obj, path: str | os.PathLike, *, binary: bool | None = None) -> Path:
    """Write an :class:`Instance`, a :class:`Plan` or any result (:func:`load` reads it).

    Plain JSON, or for an object whose arrays hold :data:`BINARY_THRESHOLD` numbers or
    more a JSON header beside the binary sidecar :func:`sidecar_path` (``binary``
    True or False decides instead); a path ending in ``.npz`` is always one binary
    file (the header inside).  See the module's "Large files".
    """
    with step(f"saving {path}"):
        return _save(obj, Path(path), binary)


def _save(obj, path: Path, binary: bool | None) -> Path:
    if not hasattr(obj, "to_dict"):
        raise TypeError(f"cannot save a {type(obj).__name__}; expected an Instance, a Plan or "
                        f"a result")
    container = path.suffix.lower() == ".npz"
    if container and binary is False:
        raise ValueError(f"binary=False cannot write {path}: a .npz path is a binary file")
    with ArraySink() as sink:
        data = obj.to_dict()
        if not isinstance(data, dict) or data.get("format") not in FORMATS:
            raise TypeError(f"cannot save a {type(obj).__name__}: not a tourplan type")
        header = to_jsonable(data)
    if container:
        text = json.dumps(header, indent=1, allow_nan=False)
        _write_npz(path, {HEADER_MEMBER: np.frombuffer(text.encode(), dtype=np.uint8),
                          **sink.arrays})
        return path
    if binary or (binary is None and sink.size >= BINARY_THRESHOLD):
        side = sidecar_path(path)
        token = uuid.uuid4().hex
        _write_npz(side, {TOKEN_MEMBER: np.array(token), **sink.arrays})
        header = {ARRAYS_META: {"file": side.name, "token": token}, **header}
        path.write_text(json.dumps(header, indent=1, allow_nan=False) + "\n")
        return path
    data = obj.to_dict()  # again without the sink: plain JSON lists
    path.write_text(json.dumps(to_jsonable(data), indent=1, allow_nan=False) + "\n")
    return path


def _write_npz(path: Path, arrays: dict) -> None:
    """``numpy.savez`` to a temporary file renamed over ``path`` (never a half-written one)."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        with tmp.open("wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _is_zip(path: Path) -> bool:
    try:
        with path.open("rb") as fh:
            return fh.read(4) == _ZIP_MAGIC
    except OSError:
        return False  # read_json reports it


def _open_npz(path: Path, what: str):
    try:
        return np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise FormatError(f"{what}: its arrays are in {path}, which is missing (keep the "
                          f"two files together)") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise FormatError(f"{what}: {path} is not a tourplan array file: {exc}") from None


def _read_container(path: Path) -> Any:
    """The JSON value of a ``.npz`` file written by :func:`save`, arrays resolved."""
    npz = _open_npz(path, str(path))
    with npz:
        if HEADER_MEMBER not in npz.files:
            raise FormatError(f"{path}: a zip/npz file without a tourplan header "
                              f"({HEADER_MEMBER!r}); not written by tourplan")
        raw = _member(npz, HEADER_MEMBER, path)
        if raw.dtype != np.uint8 or raw.ndim != 1:
            raise FormatError(f"{path}: its header is not JSON text")
        try:
            data = json.loads(raw.tobytes().decode("utf-8"), parse_constant=_no_constant)
        except (UnicodeDecodeError, ValueError) as exc:
            raise FormatError(f"{path}: its header is not JSON: {exc}") from None
        return _resolve(data, npz, str(path))


def _attach_sidecar(data: dict, path: Path) -> Any:
    """A header read from ``path`` with its ``"$arrays"`` replaced by the sidecar's arrays."""
    meta = data.pop(ARRAYS_META)
    if (not isinstance(meta, dict) or set(meta) != {"file", "token"}
            or not all(isinstance(v, str) for v in meta.values())):
        raise FormatError(f"{path}: {ARRAYS_META} must be an object of 'file' and 'token'")
    name = meta["file"]
    if name in ("", ".", "..") or "/" in name or "\\" in name:
        raise FormatError(f"{path}: {ARRAYS_META}.file must be a file name beside it, "
                          f"got {name!r:.60}")
    side = path.parent / name
    npz = _open_npz(side, str(path))
    with npz:
        token = _member(npz, TOKEN_MEMBER, side) if TOKEN_MEMBER in npz.files else None
        if token is None or token.shape != () or str(token) != meta["token"]:
            raise FormatError(f"{path}: {side} holds the arrays of another save (its token "
                              f"differs); save the object again")
        return _resolve(data, npz, str(path))


def _member(npz, key: str, where) -> np.ndarray:
    try:
        return npz[key]
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise FormatError(f"{where}: array {key!r} cannot be read: {exc}") from None


def _resolve(data: Any, npz, where: str) -> Any:
    """``data`` with every ``{"$array": key}`` replaced by that array of ``npz``."""
    def walk(value, at):
        if isinstance(value, dict):
            if ARRAY_KEY in value:
                key = value[ARRAY_KEY]
                if len(value) != 1 or not isinstance(key, str) or key not in npz.files \
                        or key in (HEADER_MEMBER, TOKEN_MEMBER):
                    raise FormatError(f"{where}: {at or 'the file'} refers to the array "
                                      f"{key!r:.60}, which is not in its array file")
                return _member(npz, key, where)
            return {k: walk(v, f"{at}.{k}" if at else str(k)) for k, v in value.items()}
        if isinstance(value, list):
            return [walk(v, f"{at}[{i}]") if isinstance(v, (dict, list)) else v
                    for i, v in enumerate(value)]
        return value
    return walk(data, "")


def load(path: str | os.PathLike):
    """Read a file written by :func:`save` (or ``--out``): an instance, a plan or a result,
    in JSON, JSON with a binary sidecar, or ``.npz``; also a route exported by
    ``tourplan export`` (GeoJSON or CSV) as a :class:`Route`.

    Every malformed input is a :class:`FormatError` naming the file and, where
    there is one, the field: text that is not UTF-8, invalid JSON (with line
    and column), a CSV or other text where JSON is expected, nesting too deep
    to read, numbers out of range (``1e400``, ``10**400``), numbers written as
    strings or booleans, unknown formats, versions or fields.

    Raises
    ------
    FormatError
        When the file is not a tourplan JSON file, lacks a field, or holds an
        invalid value.
    OSError
        When the file cannot be read (missing, a directory, no permission).
    """
    path = Path(path)
    if _is_route_csv(path):
        return read_route_csv(path)
    with step(f"loading {path}"):
        return _load(path)


def _load(path: Path):
    """:func:`load` of a tourplan JSON or npz file."""
    if _is_zip(path):
        data = _read_container(path)
    else:
        data = read_json(path)
        if isinstance(data, dict) and ARRAYS_META in data:
            data = _attach_sidecar(data, path)
    _no_booleans_among_numbers(data, str(path))
    try:
        return from_dict(data, where=str(path))
    except FormatError:
        raise
    except RecursionError:
        raise FormatError(f"{path}: nested too deeply to be a tourplan file") from None
    except (TypeError, ValueError, KeyError, IndexError, OverflowError, AttributeError) as exc:
        # a reader that met a shape it did not expect: still the file's fault, not a crash
        raise FormatError(f"{path}: malformed {type(exc).__name__}: {exc}") from None


MAX_FILE_BYTES = 2 << 30
"""Files larger than this (2 GiB) are refused before they are read."""


def _read_text(path: Path, expected: str) -> str:
    """The UTF-8 text of a file (a BOM dropped); FormatError for a file too large or not UTF-8,
    ``expected`` saying what it should have been."""
    if path.is_dir():
        raise IsADirectoryError(21, "is a directory, not a file", str(path))
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise FormatError(f"{path}: {size} bytes is too large for a tourplan file")
    raw = path.read_bytes()
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise FormatError(f"{path}: not UTF-8 text (byte {exc.start} is {raw[exc.start]:#04x}); "
                          f"{expected}") from None


def read_json(path: str | os.PathLike) -> Any:
    """The JSON value in ``path``, with every way of not being JSON turned into FormatError."""
    path = Path(path)
    text = _read_text(path, "tourplan files are UTF-8 JSON")
    head = text.lstrip()[:1]
    if head and head not in "{[" and _looks_like_csv(text):
        raise FormatError(f"{path}: this is a CSV file, not tourplan JSON; build an instance "
                          f"from it with `tourplan instance {path.name} --radius R --budget B "
                          f"[--stations STATIONS.csv] --out inst.json`")
    try:
        return json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise FormatError(f"{path}: invalid JSON at line {exc.lineno} column {exc.colno}: "
                          f"{exc.msg}") from None
    except RecursionError:
        raise FormatError(f"{path}: JSON nested too deeply to be a tourplan file") from None
    except ValueError as exc:  # e.g. an integer literal longer than Python's digit limit
        raise FormatError(f"{path}: invalid JSON: {exc}") from None


ROUTE_CSV_HEADER = "seq,kind,index,x,y,travelled,charge"


def _is_route_csv(path: Path) -> bool:
    """True for a route CSV written by :func:`export_route` (read back as a Route)."""
    try:
        with path.open("rb") as fh:
            head = fh.read(len(ROUTE_CSV_HEADER) + 3)
    except OSError:
        return False  # read_json reports it
    return head.decode("utf-8", "replace").lstrip("\ufeff").startswith(ROUTE_CSV_HEADER)


def _no_booleans_among_numbers(data: Any, where: str) -> None:
    """A list that mixes numbers and booleans (``[0, true, 2]``) is a corrupted numeric array:
    numpy would read ``true`` as 1 and no later check could tell
    (:func:`tourplan.checks.booleans_among_numbers`)."""
    at = booleans_among_numbers(data)
    if at is not None:
        raise FormatError(f"{where}: {at} mixes booleans with numbers")


def _no_constant(name: str):
    raise FormatError(f"{name} is not a JSON number (tourplan files hold finite numbers only)")


def _looks_like_csv(text: str) -> bool:
    lines = [ln for ln in text.splitlines()[:5] if ln.strip() and not ln.lstrip().startswith("#")]
    return bool(lines) and all("," in ln or "\t" in ln or ";" in ln for ln in lines)


def from_dict(data: Any, where: str = "data"):
    """The object a JSON form describes, by its ``"format"`` (an instance when absent)."""
    if not isinstance(data, dict):
        raise FormatError(f"{where}: expected a JSON object, got {type(data).__name__}")
    fmt = data.get("format", INSTANCE_FORMAT)
    if fmt == ROUTE_FORMAT and data.get("type") == "FeatureCollection":
        check_header(data, ROUTE_FORMAT, where)
        return _route_from_geojson(data, where)
    reader = FORMATS.get(fmt) if isinstance(fmt, str) else None
    if reader is None:
        raise FormatError(f"{where}: unknown format {fmt!r}; tourplan reads "
                          f"{', '.join(sorted([*FORMATS, ROUTE_FORMAT]))}")
    return reader(data, where=where)


X_Y_NAMES = (("x", "y"), ("lon", "lat"), ("lng", "lat"), ("long", "lat"),
             ("longitude", "latitude"))
"""Header column pairs :func:`read_points_table` recognises (case-insensitive, any order);
every pair but ``x, y`` is longitude/latitude (WGS84)."""

ID_NAME = "id"
"""The header column :func:`read_points_table` keeps as the points' ids (unless ``id_col``)."""

RADIUS_NAME = "radius"
"""The header column :func:`read_points_table` reads as per-point radii (unless ``radius_col``)."""


@dataclass(frozen=True)
class PointsTable:
    """What :func:`read_points_table` read: ``points`` ``(m, 2)``; ``ids`` (a tuple of
    strings when the file has an id column, else None); ``lonlat`` (True when the
    columns are longitude/latitude); ``columns`` (the two coordinate columns' names,
    ``("x", "y")`` without a header); ``header`` (whether the file has one); ``radii``
    (an ``(m,)`` array when the file has a radius column, else None)."""

    points: np.ndarray
    ids: tuple[str, ...] | None = None
    lonlat: bool = False
    columns: tuple[str, str] = ("x", "y")
    header: bool = False
    radii: np.ndarray | None = None


def _pick_columns(path: Path, lineno: int, header: list[str], x_col: str | None,
                  y_col: str | None, id_col: str | None, radius_col: str | None = None
                  ) -> tuple[int, int, int | None, bool, int | None]:
    """``(x index, y index, id index or None, lonlat, radius index or None)`` for a header
    row."""
    names = [h.strip().lower() for h in header]
    found = ", ".join(repr(h.strip()) for h in header)

    def index(name: str, option: str) -> int:
        key = name.strip().lower()
        if key not in names:
            raise FormatError(f"{path}:{lineno}: {option} {name!r} is not a column; the "
                              f"header has {found}")
        return names.index(key)

    if x_col is not None or y_col is not None:
        if x_col is None or y_col is None:
            raise FormatError(f"{path}: give both --x-col and --y-col (x_col and y_col), "
                              f"got only {'--x-col' if x_col else '--y-col'}")
        xi, yi = index(x_col, "--x-col"), index(y_col, "--y-col")
        if any((names[yi], names[xi]) == pair for pair in X_Y_NAMES[1:]):
            raise FormatError(f"{path}: --x-col {x_col!r} is a latitude and --y-col {y_col!r} "
                              f"a longitude column: x is the longitude, y the latitude")
        lonlat = any((names[xi], names[yi]) == pair for pair in X_Y_NAMES[1:])
    else:
        pair = next((p for p in X_Y_NAMES if p[0] in names and p[1] in names), None)
        if pair is None:
            raise FormatError(f"{path}:{lineno}: the header names no coordinate columns (x, y "
                              f"or lon, lat / longitude, latitude); the columns found are "
                              f"{found}; choose them with --x-col and --y-col")
        xi, yi, lonlat = names.index(pair[0]), names.index(pair[1]), pair != ("x", "y")
    if id_col is not None:
        ii = index(id_col, "--id-col")
    else:
        ii = names.index(ID_NAME) if ID_NAME in names else None
    if radius_col is not None:
        ri = index(radius_col, "--radius-col")
    else:
        ri = names.index(RADIUS_NAME) if RADIUS_NAME in names else None
    return xi, yi, ii, lonlat, ri


def read_points_table(path: str | os.PathLike, *, what: str = "points",
                      allow_empty: bool = False, x_col: str | None = None,
                      y_col: str | None = None, id_col: str | None = None,
                      radius_col: str | None = None) -> PointsTable:
    """Read points from a CSV file, picking the columns by the header's names.

    A header (a first row whose first two cells are not both numbers) names the columns: ``x, y``,
    or ``lon, lat`` / ``longitude, latitude`` (:data:`X_Y_NAMES`; case-insensitive,
    in any order and position); ``x_col`` and ``y_col`` choose others.  An ``id``
    column (or ``id_col``) is kept as the points' ids, a ``radius`` column (or
    ``radius_col``) as per-point radii (numbers, checked by the instance); every other column is
    ignored wherever it stands.  Without a header the first two columns are
    ``x, y``.  ``#`` comment lines and blank lines are skipped.  ``what`` names the
    rows in messages (``"POIs"``, ``"stations"``); ``allow_empty`` accepts a file
    without rows (no stations).  Longitude/latitude columns are checked
    (:func:`tourplan.geo.check_lonlat`), not projected: the caller projects them
    (:meth:`tourplan.Instance.from_lonlat`).

    Raises
    ------
    FormatError
        Naming the file and line of the first bad row: not UTF-8, JSON given
        where CSV is expected, too few columns, a cell that is not a number,
        a number that is not finite; a header that names no coordinates (listing
        the columns found); a latitude beyond +-90 or longitude and latitude
        swapped (naming the column).
    """
    path = Path(path)
    text = _read_text(path, "expected a CSV of x, y rows")
    if text.lstrip()[:1] in ("{", "["):
        raise FormatError(f"{path}: this is JSON, not a CSV of x, y rows (an instance file? "
                          f"pass it as the instance, not as {what})")
    rows, ids, radii = [], [], []
    cols: tuple | None = None  # from the header, when there is one
    names = ("x", "y")
    first = True
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        cells = [c.strip() for c in row if c.strip() != ""]
        if not cells or cells[0].startswith("#"):
            continue
        if first:
            first = False
            # a header, as before: the first two cells are not both numbers (so a headerless
            # file may still carry text in further columns)
            if not all(_is_number(c) for c in cells[:2]):
                cols = _pick_columns(path, lineno, row, x_col, y_col, id_col, radius_col)
                names = (row[cols[0]].strip(), row[cols[1]].strip())
                continue
            if any(c is not None for c in (x_col, y_col, id_col, radius_col)):
                raise FormatError(f"{path}: --x-col/--y-col/--id-col/--radius-col need a header "
                                  f"row; the first row {row!r:.80} starts with numbers")
        if cols is None:
            if len(cells) < 2:
                raise FormatError(f"{path}:{lineno}: expected two columns x, y, got "
                                  f"{row!r:.80}")
            xs, ys = cells[0], cells[1]
        else:
            need = max(i for i in (*cols[:3], cols[4]) if i is not None)
            if len(row) <= need or row[cols[0]].strip() == "" or row[cols[1]].strip() == "":
                raise FormatError(f"{path}:{lineno}: expected the columns {names[0]!r} and "
                                  f"{names[1]!r}, got {row!r:.80}")
            xs, ys = row[cols[0]].strip(), row[cols[1]].strip()
            if cols[2] is not None:
                ids.append(row[cols[2]].strip())
            if cols[4] is not None:
                cell = row[cols[4]].strip()
                if not _is_number(cell):
                    raise FormatError(f"{path}:{lineno}: radius {cell!r:.40} is not a number")
                radii.append(float(cell))
        try:
            x, y = float(xs), float(ys)
        except ValueError:
            raise FormatError(f"{path}:{lineno}: not a number in {row!r:.80}") from None
        if not (np.isfinite(x) and np.isfinite(y)):
            raise FormatError(f"{path}:{lineno}: {what} must be finite, got {row!r:.80}")
        rows.append((x, y))
    if not rows and not allow_empty:
        raise FormatError(f"{path}: no {what} found (expected x, y rows)")
    points = np.array(rows, dtype=float).reshape(-1, 2)
    lonlat = cols is not None and cols[3]
    if lonlat:
        try:
            geo.check_lonlat(points, str(path), names)
        except ValueError as exc:
            raise FormatError(str(exc)) from None
    return PointsTable(points=points, ids=tuple(ids) if cols and cols[2] is not None else None,
                       lonlat=bool(lonlat), columns=names, header=cols is not None,
                       radii=np.array(radii) if cols and cols[4] is not None else None)


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def read_points_csv(path: str | os.PathLike, *, what: str = "points",
                    allow_empty: bool = False, x_col: str | None = None,
                    y_col: str | None = None) -> np.ndarray:
    """The ``(m, 2)`` points of a CSV file, columns picked by header
    (:func:`read_points_table`, which also gives the ids and whether the columns
    are longitude/latitude)."""
    return read_points_table(path, what=what, allow_empty=allow_empty, x_col=x_col,
                             y_col=y_col).points


# --------------------------------------------------------------------------- route export
ROUTE_FORMAT = "tourplan.route"


def route_rows(plan) -> list[tuple]:
    """``(seq, kind, index, x, y, travelled, charge)`` per waypoint of ``plan.route``.

    ``travelled`` is the distance from the start; ``charge`` the state of
    charge on arrival under the plan's energy model (its replay,
    :meth:`tourplan.models.EnergyModel.replay`, the one the simulator checks:
    in the battery model ``B`` minus the energy spent since the last charge,
    negative where that model fails).
    """
    route = plan.route
    seg = route.segments()
    soc = plan.model.replay(plan.instance, route, seg).soc
    travelled = np.r_[0.0, np.cumsum(seg)]
    return [(t, w.kind.value, w.index, w.x, w.y, float(travelled[t]), float(soc[t]))
            for t, w in enumerate(route)]


def export_route(plan, path: str | os.PathLike, fmt: str = "csv") -> Path:
    """Write the route's waypoints as CSV (``fmt="csv"``) or GeoJSON (``"geojson"``).

    The CSV has a header ``seq,kind,index,x,y,travelled,charge`` (see
    :func:`route_rows`) and is read back by :func:`load` (or :func:`read_route_csv`).  The
    GeoJSON is a FeatureCollection of one LineString (the whole route) and one
    Point per waypoint (properties ``seq``, ``kind``, ``index``,
    ``travelled``, ``charge``); its coordinates are the instance's planar
    ``x, y``, not longitude and latitude, unless the instance was built in
    degrees.  :func:`load` reads it back as a :class:`~tourplan.route.Route`.
    For the mission formats (WGS84 GeoJSON, KML, QGroundControl, WPL) see
    :func:`tourplan.mission.export`.
    """
    path = Path(path)
    chunks = route_chunks(plan, fmt)  # an unknown fmt fails before the file is opened
    with path.open("w", newline="") as fh:
        fh.writelines(chunks)
    return path


def route_text(plan, fmt: str = "csv") -> str:
    """The text :func:`export_route` writes (``fmt`` ``"csv"`` or planar ``"geojson"``)."""
    return "".join(route_chunks(plan, fmt))


CSV_BATCH = 10_000
"""Rows per piece of a streamed CSV."""


def route_chunks(plan, fmt: str = "csv"):
    """:func:`route_text` in pieces (rows in batches of :data:`CSV_BATCH`, GeoJSON feature by
    feature), for writing a large route without building its whole text."""
    if fmt not in ("csv", "geojson"):
        raise ValueError(f"unknown export format {fmt!r}; valid: csv, geojson")
    rows = route_rows(plan)
    if fmt == "csv":
        # under a model with time: seconds on arrival at and on leaving each waypoint
        clock = plan.model.timing(plan.instance, plan.route)
        return _csv_chunks(rows, None if clock is None else (clock.arrive, clock.depart))
    return _geojson_chunks(plan, rows)


def _csv_chunks(rows, times=None):
    header = tuple(ROUTE_CSV_HEADER.split(",")) + (("arrive", "depart") if times else ())
    for at in range(0, max(len(rows), 1), CSV_BATCH):
        fh = io.StringIO()
        w = csv.writer(fh)
        if at == 0:
            w.writerow(header)
        for t in range(at, min(at + CSV_BATCH, len(rows))):
            r = rows[t]
            clock = (f"{times[0][t]:.9g}", f"{times[1][t]:.9g}") if times else ()
            w.writerow([r[0], r[1], r[2], repr(r[3]), repr(r[4]), f"{r[5]:.9g}",
                        f"{r[6]:.9g}", *clock])
        yield fh.getvalue()


def _geojson_chunks(plan, rows):
    def features():
        yield {"type": "Feature", "geometry": {"type": "LineString",
                                               "coordinates": [[r[3], r[4]] for r in rows]},
               "properties": {"what": "route", "length": rows[-1][5] if rows else 0.0}}
        for r in rows:
            yield {"type": "Feature", "geometry": {"type": "Point", "coordinates": [r[3], r[4]]},
                   "properties": dict(zip(("seq", "kind", "index"), r[:3], strict=True),
                                      travelled=r[5], charge=r[6])}

    head = {"type": "FeatureCollection", "format": ROUTE_FORMAT, "version": FORMAT_VERSION,
            "name": plan.instance.name}
    return json_chunks(head, "features", features())


def _route_from_geojson(data, where: str):
    from .route import Route

    feats = data.get("features")
    if not isinstance(feats, list):
        raise FormatError(f"{where}: features must be a list")
    wps = []
    for t, f in enumerate(feats):
        try:
            props, geom = f["properties"], f["geometry"]
            if geom["type"] != "Point":
                continue
            x, y = geom["coordinates"]
            kind, index, seq = props["kind"], props["index"], props["seq"]
        except (KeyError, TypeError, ValueError):
            raise FormatError(f"{where}: features[{t}] is not a route waypoint") from None
        if not isinstance(kind, str) or any(isinstance(v, bool) or not isinstance(v, int)
                                            for v in (index, seq)):
            raise FormatError(f"{where}: features[{t}]: kind, index and seq have wrong types")
        wps.append((number(seq, f"{where}: features[{t}].seq"), kind, index,
                    number(x, f"{where}: features[{t}].x"), number(y, f"{where}: features[{t}].y")))
    wps.sort()
    try:
        return Route.from_waypoints([w[1:] for w in wps])
    except ValueError as exc:
        raise FormatError(f"{where}: {exc}") from None


def read_route_csv(path: str | os.PathLike):
    """The :class:`~tourplan.route.Route` in a CSV written by :func:`export_route`."""
    from .route import Route

    path = Path(path)
    wps = []
    with path.open(newline="") as fh:
        for lineno, row in enumerate(csv.DictReader(fh), start=2):
            try:
                wps.append((row["kind"], int(row["index"]), float(row["x"]), float(row["y"])))
            except (KeyError, TypeError, ValueError):
                raise FormatError(f"{path}:{lineno}: not a route waypoint row") from None
    try:
        return Route.from_waypoints(wps)
    except ValueError as exc:
        raise FormatError(f"{path}: {exc}") from None
