"""Instance families for gap sweeps: the paper's setup, clustered POIs, TSPLIB, files.

Every generator is deterministic in its ``seed`` (``numpy.random.default_rng``)
and returns a :class:`~tourplan.instance.Instance` whose ``name`` says how it
was made, so a row of ``runs.csv`` can be traced back to its instance.

All generated families live in the paper's world: a ``50 x 50`` square
centred at the origin, start ``s = (0, 0)``, sensing radius ``r = 1``, budget
``B = budget %`` of the square's diagonal and ``round(stations % of the
area)`` stations drawn uniformly (section V of the paper).  They differ only
in where the POIs are:

``paper``
    Uniform in the square (:meth:`Instance.paper`).
``clustered``
    Gaussian clusters (:func:`clustered`): a few dense groups, the setting
    where grid covers waste most disks and tours have long empty legs.
``tsplib``
    The node coordinates of the TSPLIB files in ``tests/data/tsplib``,
    scaled uniformly (aspect kept) to span the square and centred on the
    origin (:func:`tsplib`); a seeded random subset of ``n`` nodes when
    ``n`` is smaller than the file.  Stations are drawn as in ``paper``.
    Their known optimal tours do not apply: the tour stage runs over
    cover centres, not the TSPLIB nodes.

``cetsp`` / ``cetsp:DIR``
    The close-enough TSP benchmark (:mod:`tourplan.cetsp`): every entry of
    ``DIR/BEST_KNOWN.json`` whose file is in ``DIR`` (plain ``cetsp``: the
    files shipped in ``tests/data/cetsp``), with its radius factor, the
    depot as the start, no stations and a budget that never binds; ``n``,
    seeds, budget and stations do not apply.  The label carries the
    published best tour and proven optimum (:func:`cetsp_reference`), and
    the report shows the energy stage's leg-model lengths over them.

Any other family name is read as an instance file (``tp.load`` JSON, or a
TSPLIB ``.tsp`` file made into an instance as for ``tsplib``).

References
----------
A. Ghosh, A. Dutta, B. Sotolongo, "Minimalist Coverage and Energy-Aware Tour
Planning for a Mobile Robot", section V-A (the paper's setup).
G. Reinelt, "TSPLIB - a traveling salesman problem library", ORSA J. Comput.
3(4), 1991.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FormatError, TourplanError
from ..instance import PAPER_SIDE, Instance

__all__ = ["FAMILIES", "InstanceSpec", "clustered", "tsplib", "tsplib_files", "instances",
           "TSPLIB_DIR", "CETSP_DIR", "cetsp", "cetsp_reference"]

FAMILIES = ("paper", "clustered", "tsplib", "cetsp")
TSPLIB_DIR = Path(__file__).resolve().parents[2] / "tests" / "data" / "tsplib"
"""Where the ``tsplib`` family reads its files (the repository's test data)."""
CETSP_DIR = Path(__file__).resolve().parents[2] / "tests" / "data" / "cetsp"
"""Where the ``cetsp`` family reads its files when no directory is given (``cetsp:DIR``)."""


@dataclass(frozen=True)
class InstanceSpec:
    """One instance of a sweep and the key it is filed under in ``runs.csv``."""

    family: str
    label: str
    n: int
    seed: int
    instance: Instance


def _stations(rng, stations_pct: float, side: float) -> np.ndarray:
    k = math.floor(stations_pct / 100 * side * side + 0.5)
    half = side / 2
    return rng.uniform(-half, half, size=(k, 2))


def _budget(budget_pct: float, side: float) -> float:
    return budget_pct / 100 * side * math.sqrt(2)


def clustered(n: int, budget_pct: float = 10.0, stations_pct: float = 7.0, seed: int = 0, *,
              clusters: int | None = None, spread: float = 2.5,
              side: float = PAPER_SIDE) -> Instance:
    """POIs in Gaussian clusters inside the paper's square.

    Parameters
    ----------
    n
        Number of POIs (>= 1).
    budget_pct, stations_pct
        Budget in % of the diagonal, stations in % of the area (as in the paper).
    seed
        Seed of the ``numpy.random.default_rng`` drawing, in this order, the
        cluster centres, the POIs' clusters, their offsets and the stations.
    clusters
        Number of clusters (default ``max(2, round(sqrt(n) / 2))``).
    spread
        Standard deviation of each cluster, in units of ``r = 1``.  POIs falling
        outside the square are clipped onto its border.
    side
        Side of the square.

    Returns
    -------
    Instance
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    if not (np.isfinite(spread) and spread > 0):
        raise ValueError(f"spread must be finite and > 0, got {spread!r}")
    c = max(2, round(math.sqrt(n) / 2)) if clusters is None else int(clusters)
    if c < 1:
        raise ValueError(f"clusters must be >= 1, got {clusters!r}")
    rng = np.random.default_rng(seed)
    half = side / 2
    # keep centres off the border so clusters are not cut in half
    centres = rng.uniform(-half + 2 * spread, half - 2 * spread, size=(c, 2))
    member = rng.integers(0, c, size=int(n))
    pois = np.clip(centres[member] + rng.normal(0.0, spread, size=(int(n), 2)), -half, half)
    stations = _stations(rng, stations_pct, side)
    name = f"clustered n={n} B={budget_pct:g}% C={stations_pct:g}% seed={seed} clusters={c}"
    return Instance(pois=pois, radius=1.0, budget=_budget(budget_pct, side), stations=stations,
                    name=name)


def tsplib_files(directory: str | Path = TSPLIB_DIR) -> list[Path]:
    """The ``.tsp`` files of ``directory``, sorted by name."""
    directory = Path(directory)
    files = sorted(directory.glob("*.tsp"))
    if not files:
        raise TourplanError(f"tsplib family: no .tsp files in {directory}")
    return files


def tsplib(path: str | Path, n: int | None = None, budget_pct: float = 10.0,
           stations_pct: float = 7.0, seed: int = 0, *, side: float = PAPER_SIDE) -> Instance:
    """An instance from a TSPLIB file's node coordinates, scaled into the paper's square.

    The nodes are scaled by one factor so that the larger side of their
    bounding box is ``side`` and centred on the origin (the start); ``r = 1``,
    and stations and budget as in the paper.  With ``n`` smaller than the
    file's dimension a seeded random subset of ``n`` nodes is kept.

    Parameters
    ----------
    path
        A TSPLIB ``.tsp`` file with node coordinates.
    n
        Number of nodes to keep (None: all).
    budget_pct, stations_pct
        As in :meth:`Instance.paper`.
    seed
        Seed of the ``numpy.random.default_rng`` choosing the subset, then the stations.

    Raises
    ------
    FormatError
        When the file is not a readable TSPLIB file or has no coordinates.
    """
    from ..tsplib import read_tsplib

    path = Path(path)
    pts, name, _ = read_tsplib(path)
    if pts is None:
        raise FormatError(f"{path}: TSPLIB file has no NODE_COORD_SECTION")
    rng = np.random.default_rng(seed)
    pts = np.asarray(pts, dtype=float)
    if n is not None and n < len(pts):
        pts = pts[np.sort(rng.choice(len(pts), size=int(n), replace=False))]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    scale = side / max(float((hi - lo).max()), 1e-300)
    pois = (pts - (lo + hi) / 2) * scale
    stations = _stations(rng, stations_pct, side)
    label = f"tsplib {name} n={len(pois)} B={budget_pct:g}% C={stations_pct:g}% seed={seed}"
    return Instance(pois=pois, radius=1.0, budget=_budget(budget_pct, side), stations=stations,
                    name=label)


def _cetsp_label(key: str, file: str, factor: float, best: float, proven) -> str:
    opt = "none" if proven is None else repr(proven)
    return f"cetsp {key} ({file} x{factor:g}; best known {best!r}, proven {opt})"


_CETSP_LABEL = re.compile(r"^cetsp .*; best known (\S+), proven (\S+)\)$")


def cetsp_reference(label: str) -> tuple[float, float | None] | None:
    """The published ``(best known, proven optimum or None)`` a ``cetsp`` family label
    carries; None for any other label.

    The label is what ``runs.csv`` keeps of an instance, so a report rendered from
    a resumed sweep finds its references there.
    """
    m = _CETSP_LABEL.match(label)
    if m is None:
        return None
    try:
        best = float(m.group(1))
        proven = None if m.group(2) == "none" else float(m.group(2))
    except ValueError:
        return None
    return best, proven


def cetsp(directory: str | Path = CETSP_DIR) -> list[InstanceSpec]:
    """The ``cetsp`` family: one spec per ``BEST_KNOWN.json`` entry whose file is in ``directory``.

    Raises
    ------
    FormatError
        When ``directory`` has no ``BEST_KNOWN.json`` or none of its files, or
        a file is malformed (naming the file and line).
    """
    from ..cetsp import read_best_known

    directory = Path(directory)
    best_file = directory / "BEST_KNOWN.json"
    if not best_file.is_file():
        raise FormatError(f"cetsp family: no BEST_KNOWN.json in {directory}")
    out = []
    for bk in read_best_known(best_file):
        path = directory / bk.file
        if not path.is_file():
            continue
        label = _cetsp_label(bk.key, bk.file, bk.radius_factor, bk.best_known,
                             bk.proven_optimum)
        inst = Instance.from_cetsp(path, bk.radius_factor, name=label)
        out.append(InstanceSpec("cetsp", label, inst.n, 0, inst))
    if not out:
        raise FormatError(f"cetsp family: none of the files {best_file} lists is in {directory}")
    return out


def _from_file(path: Path, budget_pct: float, stations_pct: float) -> Instance:
    if not path.is_file():
        raise FormatError(f"--family {path}: neither a family ({', '.join(FAMILIES)}) "
                          f"nor an existing file")
    if path.suffix.lower() == ".tsp":
        return tsplib(path, None, budget_pct, stations_pct, 0)
    from ..io import load
    from ..plan import Plan

    try:
        obj = load(path)
    except FormatError:
        raise
    except (ValueError, UnicodeDecodeError) as exc:
        raise FormatError(f"{path}: not a tourplan instance file ({exc})") from None
    # refused as `tourplan plan` refuses them: a sweep plans an instance afresh
    if isinstance(obj, Plan):
        raise FormatError(f"--family {path} is a saved plan, not an instance: write its "
                          f"instance with `tourplan instance {path} --out inst.json` and give "
                          f"that")
    if not isinstance(obj, Instance):
        raise FormatError(f"--family {path} holds a {type(obj).__name__}, not an instance")
    return obj


def instances(families, n=(30,), seeds=1, budget: float = 10.0, stations: float = 7.0,
              ) -> list[InstanceSpec]:
    """Build every instance of a sweep, in a fixed order.

    Parameters
    ----------
    families
        Family names (``paper``, ``clustered``, ``tsplib``, ``cetsp`` or ``cetsp:DIR``) and
        instance file paths.
    n
        POI counts (generated families; ``tsplib`` subsamples, files ignore it).
    seeds
        Number of seeds ``0..seeds-1`` or an explicit list (files use seed 0 only).
    budget, stations
        Budget (% of the diagonal) and stations (% of the area).

    Raises
    ------
    FormatError
        For a family that is neither a known name nor a readable instance file
        (one line naming it).
    """
    if isinstance(families, (str, Path)):
        families = [families]
    seed_list = list(range(seeds)) if isinstance(seeds, (int, np.integer)) else list(seeds)
    n_list = [int(v) for v in (n if np.iterable(n) else [n])]
    if not seed_list or not n_list:
        raise ValueError(f"need at least one n and one seed, got n={n!r}, seeds={seeds!r}")
    out: list[InstanceSpec] = []
    for fam in families:
        fam_s = str(fam)
        if fam_s == "paper":
            for size in n_list:
                for s in seed_list:
                    inst = Instance.paper(size, budget, stations, s)
                    out.append(InstanceSpec("paper", inst.name, size, s, inst))
        elif fam_s == "clustered":
            for size in n_list:
                for s in seed_list:
                    inst = clustered(size, budget, stations, s)
                    out.append(InstanceSpec("clustered", inst.name, size, s, inst))
        elif fam_s == "tsplib":
            for path in tsplib_files():
                for size in n_list:
                    for s in seed_list:
                        inst = tsplib(path, size, budget, stations, s)
                        out.append(InstanceSpec("tsplib", inst.name, inst.n, s, inst))
        elif fam_s == "cetsp" or fam_s.startswith("cetsp:"):
            out.extend(cetsp(fam_s.partition(":")[2] or CETSP_DIR))
        else:
            path = Path(fam_s)
            inst = _from_file(path, budget, stations)
            out.append(InstanceSpec("file", str(path), inst.n, 0, inst))
    # a tsplib file smaller than n gives the same instance for several n: keep one
    seen, unique = set(), []
    for spec in out:
        key = (spec.family, spec.label)
        if key not in seen:
            seen.add(key)
            unique.append(spec)
    return unique
