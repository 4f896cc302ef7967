"""No-fly zones and the obstacle-avoiding travel metric.

A :class:`Zones` holds the polygons a robot may not enter, each grown by a
``buffer`` (metres, the safety margin), and measures travel as the shortest
path that avoids them: a straight segment when it enters no zone, else a
polyline that bends at vertices of the buffered zones (a shortest path among
polygonal obstacles bends only there).  Touching the boundary of a buffered
zone is allowed; entering its interior is not.

The work is lazy and vectorised:

- the visibility graph over the vertices of the buffered zones is built on
  first use (every vertex pair tested at once, by an STRtree query of
  LineStrings against the zones) and its all-pairs shortest paths computed
  with :func:`scipy.sparse.csgraph.shortest_path`;
- for a point, the vertices it sees and its shortest distance to every vertex
  are computed the first time a method asks for a distance from it, and
  cached by its coordinates;
- a distance between two points is the straight one when the segment is free,
  else ``min_v reach(p)[v] + |v - q|`` over the vertices ``v`` that ``q`` sees.

:func:`travel` and :func:`travel_pairs` are the one travel metric of tourplan
(an instance without zones gets the Euclidean distance, computed as before);
:meth:`Zones.expand` turns a route's hops into the polylines flown, with the
bend points as :attr:`~tourplan.route.Kind.VIA` waypoints.

Examples
--------
>>> z = Zones([[(1, -1), (2, -1), (2, 2), (1, 2)]])       # a 1 x 3 box across the way
>>> round(float(z.pairs([[0, 0]], [[3, 0]])[0]), 6)       # around its two lower corners
3.828427
>>> z.path([0, 0], [3, 0]).tolist()
[[1.0, -1.0], [2.0, -1.0]]
"""

from __future__ import annotations

import numba
import numpy as np
import shapely
import shapely.ops
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path
from shapely.geometry import MultiPolygon, Polygon

from .geometry import distance_matrix

__all__ = ["Zones", "as_zones", "travel", "travel_pairs", "expand_route", "admissible_cover",
           "read_zones", "MITRE_LIMIT"]

MITRE_LIMIT = 4.0
"""Mitre limit of the buffer: corners are mitred (a buffered square stays a square), sharper
ones bevelled at ``MITRE_LIMIT * buffer`` from the corner, so a buffered zone always holds
the round buffer (every point within ``buffer`` of the zone)."""



def _ring(value, where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where} must be a polygon or a ring of (x, y) points, got "
                         f"{value!r:.60}") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{where} must be a ring of (x, y) points, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{where} has non-finite coordinates")
    return arr


def _polygons(value, where: str) -> list[Polygon]:
    """One zone as shapely polygons: a Polygon, a MultiPolygon (its parts), a ring of
    ``(x, y)`` points, or a list of rings (the exterior, then holes) as in GeoJSON."""
    if isinstance(value, MultiPolygon):
        return [g for g in value.geoms]
    if isinstance(value, Polygon):
        return [value]
    if isinstance(value, shapely.Geometry):
        raise ValueError(f"{where} must be a polygon, got a {value.geom_type}")
    try:
        nested = (len(value) > 0 and len(value[0]) > 0 and hasattr(value[0][0], "__len__"))
    except TypeError:
        raise ValueError(f"{where} must be a polygon or a ring of (x, y) points, got "
                         f"{value!r:.60}") from None
    try:
        if nested:
            rings = [_ring(r, f"{where} ring {j}") for j, r in enumerate(value)]
            return [Polygon(rings[0], rings[1:])]
        return [Polygon(_ring(value, where))]
    except (ValueError, shapely.errors.GEOSException) as exc:
        if str(exc).startswith(where):
            raise
        raise ValueError(f"{where} is not a valid polygon: {exc}") from None


def as_zones(zones, buffer: float = 0.0, where: str = "zones") -> Zones | None:
    """``zones`` as a :class:`Zones` (None for None or an empty list); a Zones with another
    buffer is rebuilt with ``buffer``."""
    if zones is None:
        return None
    if isinstance(zones, Zones):
        return zones if zones.buffer == float(buffer) else Zones(zones.polygons, buffer,
                                                                  where=where)
    if isinstance(zones, (Polygon, MultiPolygon)):
        zones = [zones]
    if hasattr(zones, "__len__") and len(zones) == 0:
        return None
    return Zones(zones, buffer, where=where)


class Zones:
    """No-fly zones with a buffer, and shortest obstacle-avoiding paths around them.

    Parameters
    ----------
    zones
        A sequence of zones, each a shapely Polygon (a MultiPolygon counts as its
        parts, in order), a ring of ``(x, y)`` points, or a list of rings (the
        exterior, then holes), in the instance's planar coordinates.
    buffer
        Margin ``>= 0`` (same unit as the coordinates) every zone is grown by; the
        robot may touch the boundary of the buffered zone.
    where
        Name used in error messages (``"Instance.zones"``).

    Raises
    ------
    ValueError
        A zone that is not a valid polygon (naming its index and why), an empty
        one, or a negative or non-finite buffer.

    Attributes
    ----------
    polygons
        The zones as given (tuple of Polygons).
    buffer
        The margin.
    buffered
        ``(z,)`` array of the buffered polygons (what travel avoids).
    vertices
        ``(v, 2)`` vertices of the buffered zones that lie in no zone's interior
        (the nodes of the visibility graph).
    union
        The buffered zones merged, with every pocket they enclose filled (a pocket
        cannot be reached from outside): no service location, start or station
        may lie in its interior.
    """

    def __init__(self, zones, buffer: float = 0.0, *, where: str = "zones"):
        if isinstance(buffer, bool) or not isinstance(buffer, (int, float, np.floating,
                                                               np.integer)):
            raise ValueError(f"{where} buffer must be a number, got {buffer!r:.60}")
        if not (np.isfinite(buffer) and buffer >= 0):
            raise ValueError(f"{where} buffer must be finite and >= 0, got {buffer!r}")
        if isinstance(zones, (Polygon, MultiPolygon)) or not hasattr(zones, "__iter__"):
            raise ValueError(f"{where} must be a list of polygons, got {zones!r:.60}")
        polys: list[Polygon] = []
        for i, z in enumerate(zones):
            for p in _polygons(z, f"{where}[{i}]"):
                if not p.is_valid:
                    raise ValueError(f"{where}[{i}] is not a valid polygon: "
                                     f"{shapely.is_valid_reason(p)}")
                if p.is_empty or p.area <= 0:
                    raise ValueError(f"{where}[{i}] is not a valid polygon: it is empty or "
                                     f"has no area")
                polys.append(p)
        if not polys:
            raise ValueError(f"{where} holds no polygon")
        self.polygons: tuple[Polygon, ...] = tuple(polys)
        self.buffer = float(buffer)
        arr = np.array(polys, dtype=object)
        if self.buffer > 0:
            arr = shapely.buffer(arr, self.buffer, join_style="mitre", mitre_limit=MITRE_LIMIT)
        self.buffered: np.ndarray = arr
        shapely.prepare(self.buffered)
        self._edges, self._zptr, self._bbox = _edge_table(self.buffered)
        lo, hi = self._bbox[:, :2].min(axis=0), self._bbox[:, 2:4].max(axis=0)
        # lengths below this are rounding: a point this close to an edge is on it
        self._tol = 1e-9 * float(np.hypot(*(hi - lo))) + 64 * np.finfo(float).eps * float(
            np.abs(self._bbox[:, :4]).max())
        union = shapely.union_all(self.buffered)
        # a pocket that zones enclose cannot be reached from outside: it counts as a zone
        self.union = shapely.union_all([Polygon(g.exterior) for g in getattr(
            union, "geoms", [union]) if isinstance(g, Polygon)])
        shapely.prepare(self.union)
        self.vertices = self._nodes()
        self._graph: tuple[np.ndarray, np.ndarray] | None = None
        self._shrunk = None
        self._grown = None
        self._cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    # ------------------------------------------------------------ description
    def __len__(self) -> int:
        return len(self.polygons)

    def __repr__(self) -> str:
        return (f"Zones({len(self)} zone(s), buffer={self.buffer:g}, "
                f"{len(self.vertices)} graph vertices)")

    def __eq__(self, other) -> bool:
        if not isinstance(other, Zones):
            return NotImplemented
        return self.buffer == other.buffer and len(self) == len(other) and all(
            shapely.equals_exact(a, b, 0.0) for a, b in zip(self.polygons, other.polygons,
                                                            strict=True))

    __hash__ = None

    def to_json(self) -> list:
        """The zones as GeoJSON-style polygon coordinates (a list of rings each)."""
        return [[np.asarray(p.exterior.coords).tolist()]
                + [np.asarray(h.coords).tolist() for h in p.interiors] for p in self.polygons]

    def map(self, fn) -> Zones:
        """The zones with every coordinate array mapped by ``fn((k, 2)) -> (k, 2)``, same
        buffer (projecting lon/lat zones to metres)."""
        return Zones([shapely.transform(p, fn) for p in self.polygons], self.buffer)

    # ------------------------------------------------------------ geometry
    def _nodes(self) -> np.ndarray:
        # a shortest path bends only at convex corners of the merged zones
        from shapely.geometry.polygon import orient

        keep = []
        for g in getattr(self.union, "geoms", [self.union]):
            xy = np.asarray(orient(g, 1.0).exterior.coords)[:-1]  # counter-clockwise
            a, b = xy - np.roll(xy, 1, axis=0), np.roll(xy, -1, axis=0) - xy
            keep.append(xy[a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] > 0])
        pts = np.unique(np.vstack(keep), axis=0) if keep else np.empty((0, 2))
        inside = self.inside(pts)
        return np.ascontiguousarray(pts[~inside])

    def inside(self, points) -> np.ndarray:
        """Boolean ``(k,)``: the point lies in the interior of a buffered zone or in a pocket
        the zones enclose (:attr:`union`)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        if not len(pts):
            return np.zeros(0, dtype=bool)
        return shapely.contains_xy(self.union, pts[:, 0], pts[:, 1])

    def unseen(self, points, radius) -> np.ndarray:
        """Indices of the points whose disk of ``radius`` (one number, or one per point)
        lies wholly inside the zones (no point from which to serve them; the disk is a
        64-gon inscribed in it)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        near = np.flatnonzero(shapely.dwithin(self.union, shapely.points(pts), 0.0))
        if not len(near):
            return near
        r = np.broadcast_to(np.asarray(radius, dtype=float), (len(pts),))[near]
        disks = shapely.buffer(shapely.points(pts[near]), r, quad_segs=16)
        return near[shapely.covered_by(disks, self.union)]

    def zone_of(self, point) -> int | None:
        """Index of the first buffered zone whose interior holds ``point`` (None for none)."""
        x, y = np.asarray(point, dtype=float).reshape(2)
        hit = np.flatnonzero(shapely.contains_xy(self.buffered, x, y))
        return int(hit[0]) if len(hit) else None

    def crossings(self, P, Q) -> tuple[np.ndarray, np.ndarray]:
        """The (segment, zone) pairs where segment ``P[i] -> Q[i]`` enters the interior of a
        buffered zone: two index arrays (touching the boundary is not entering)."""
        P = np.ascontiguousarray(np.asarray(P, dtype=float).reshape(-1, 2))
        Q = np.ascontiguousarray(np.asarray(Q, dtype=float).reshape(-1, 2))
        if not len(P):
            return np.zeros(0, np.intp), np.zeros(0, np.intp)
        first = _first_entered(P, Q, self._edges, self._zptr, self._bbox, self._tol)
        si = np.flatnonzero(first >= 0)
        return si, first[si].astype(np.intp)

    def entered(self, P, Q) -> tuple[np.ndarray, np.ndarray]:
        """The (segment, zone) pairs where segment ``P[i] -> Q[i]`` enters a buffered zone,
        found by shapely (the simulator's check, independent of :meth:`crossings`, which
        the planner uses): a segment enters when it meets the zone shrunk by
        ``1e-6`` x the zones' extent (a dent smaller than that is rounding)."""
        P = np.asarray(P, dtype=float).reshape(-1, 2)
        Q = np.asarray(Q, dtype=float).reshape(-1, 2)
        if self._shrunk is None:
            shrunk = shapely.buffer(self.buffered, -1e3 * self._tol, join_style="mitre")
            self._shrunk = shapely.STRtree(shrunk)
        if not len(P):
            return np.zeros(0, np.intp), np.zeros(0, np.intp)
        same = (P == Q).all(axis=1)
        geoms = np.where(same, shapely.points(P),
                         shapely.linestrings(np.stack([P, np.where(same[:, None], P, Q)],
                                                      axis=1)))
        si, zi = self._shrunk.query(geoms, predicate="intersects")
        by = np.lexsort((zi, si))
        return si[by], zi[by]

    def blocked(self, P, Q) -> np.ndarray:
        """Boolean ``(k,)``: the straight segment ``P[i] -> Q[i]`` enters a zone."""
        P = np.asarray(P, dtype=float).reshape(-1, 2)
        out = np.zeros(len(P), dtype=bool)
        out[self.crossings(P, Q)[0]] = True
        return out

    # ------------------------------------------------------------ the graph
    def graph(self) -> tuple[np.ndarray, np.ndarray]:
        """``(dist, pred)``: all-pairs shortest paths of the visibility graph over
        :attr:`vertices` (built and cached on first call)."""
        if self._graph is None:
            V = self.vertices
            nv = len(V)
            i, j = np.triu_indices(nv, 1)
            free = ~self.blocked(V[i], V[j])
            i, j = i[free], j[free]
            w = np.maximum(np.hypot(*(V[i] - V[j]).T), np.finfo(float).tiny)
            g = csr_matrix((w, (i, j)), shape=(nv, nv))
            dist, pred = shortest_path(g, method="D", directed=False, return_predecessors=True)
            self._graph = (dist, pred)
        return self._graph

    def _rows(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per point: distance to each vertex it sees (inf otherwise) and its shortest
        distance to each vertex around the zones; cached by coordinates."""
        pts = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 2))
        nv = len(self.vertices)
        see = np.empty((len(pts), nv))
        reach = np.empty((len(pts), nv))
        keys = [p.tobytes() for p in pts]
        todo = [t for t, k in enumerate(keys) if k not in self._cache]
        if todo:
            new = np.ascontiguousarray(np.unique(pts[todo], axis=0))
            d = distance_matrix(new, self.vertices) if nv else np.zeros((len(new), 0))
            if nv:
                d[_blocked_matrix(new, self.vertices, False, self._edges, self._zptr,
                                  self._bbox, self._tol)] = np.inf
            r = _min_plus(d, self.graph()[0]) if nv else d
            for t in range(len(new)):
                self._cache[new[t].tobytes()] = (d[t], r[t])
        for t, k in enumerate(keys):
            see[t], reach[t] = self._cache[k]
        return see, reach

    # ------------------------------------------------------------ distances
    def pairs(self, P, Q) -> np.ndarray:
        """Shortest obstacle-avoiding distance from ``P[i]`` to ``Q[i]`` (``(k,)``; inf when
        no path exists)."""
        P = np.asarray(P, dtype=float).reshape(-1, 2)
        Q = np.asarray(Q, dtype=float).reshape(-1, 2)
        out = np.hypot(*(P - Q).T)
        bad = np.flatnonzero(self.blocked(P, Q))
        if len(bad):
            _, rp = self._rows(P[bad])
            sq, _ = self._rows(Q[bad])
            out[bad] = (rp + sq).min(axis=1, initial=np.inf)
        return out

    def matrix(self, A, B=None) -> np.ndarray:
        """``(a, b)`` shortest obstacle-avoiding distances between the rows of ``A`` and
        ``B`` (``B`` None: ``A`` with itself, symmetric with a zero diagonal)."""
        A = np.asarray(A, dtype=float).reshape(-1, 2)
        sym = B is None
        B = A if sym else np.asarray(B, dtype=float).reshape(-1, 2)
        D = distance_matrix(A, B)
        if not len(A) or not len(B):
            return D
        A, B = np.ascontiguousarray(A), np.ascontiguousarray(B)
        hit = _blocked_matrix(A, B, sym, self._edges, self._zptr, self._bbox, self._tol)
        rows, cols = hit.any(axis=1), hit.any(axis=0)
        if rows.any():
            # only the blocked pairs: min over the vertices of reach(a) + |v - b|
            reach = np.zeros((len(A), len(self.vertices)))
            see = np.zeros((len(B), len(self.vertices)))
            reach[rows] = self._rows(A[rows])[1]
            see[cols] = self._rows(B[cols])[0]
            _via(D, hit, reach, see, sym)
        return D

    def path(self, p, q) -> np.ndarray:
        """The bend points (``(k, 2)``, ``k = 0`` for a free segment) of a shortest path
        from ``p`` to ``q``.

        Raises
        ------
        ValueError
            When no path joins them (one of them is shut in by zones).
        """
        p = np.asarray(p, dtype=float).reshape(1, 2)
        q = np.asarray(q, dtype=float).reshape(1, 2)
        if not self.blocked(p, q)[0]:
            return np.empty((0, 2))
        see_p, _ = self._rows(p)
        see_q, reach_q = self._rows(q)
        dist, pred = self.graph()
        # the last vertex v before q, then the first vertex u after p
        tot = (see_p[0][:, None] + dist).min(axis=0) + see_q[0] if len(dist) else see_q[0]
        v = int(np.argmin(tot))
        if not np.isfinite(tot[v]):
            raise ValueError(f"no path around the zones joins ({p[0, 0]:.6g}, {p[0, 1]:.6g}) "
                             f"and ({q[0, 0]:.6g}, {q[0, 1]:.6g})")
        u = int(np.argmin(see_p[0] + dist[:, v]))
        chain = [v]
        while chain[-1] != u:
            chain.append(int(pred[u, chain[-1]]))
        return self.vertices[chain[::-1]].copy()

    def expand(self, route):
        """``route`` with every hop that enters a zone replaced by its shortest path: the
        bend points inserted as :attr:`~tourplan.route.Kind.VIA` waypoints (index -1), so
        the sum of the straight segments is the travel metric.  Free hops are unchanged."""
        from .route import Kind, Route  # noqa: PLC0415  (route is core, imported lazily)

        if len(route) < 2:
            return route
        pts = route.points
        bad = set(np.flatnonzero(self.blocked(pts[:-1], pts[1:])).tolist())
        if not bad:
            return route
        wps = []
        for t, w in enumerate(route):
            wps.append(w)
            if t in bad:
                wps += [(Kind.VIA, -1, x, y) for x, y in self.path(pts[t], pts[t + 1])]
        return Route.from_waypoints(wps)

    # ------------------------------------------------------------ placing points
    def admissible(self, point, within: list | None = None, radius=0.0):
        """The nearest point to ``point`` outside every zone (on or beyond its boundary)
        and within ``radius`` (one number, or one per point of ``within``) of every point
        of ``within``; None when there is none.

        The region is the intersection of the disks (polygons inscribed in them) minus
        the zones grown by a hair (``100`` x the rounding tolerance of the crossing
        test), so the point returned is strictly outside every zone and strictly
        inside every disk.
        """
        c = np.asarray(point, dtype=float).reshape(2)
        if within is None or not len(within):
            region = shapely.box(*(c - 1e9), *(c + 1e9))
        else:
            W = np.asarray(within, dtype=float).reshape(-1, 2)
            r = np.broadcast_to(np.asarray(radius, dtype=float), (len(W),))
            disks = shapely.buffer(shapely.points(W), r * (1 - 1e-9), quad_segs=32)
            region = shapely.intersection_all(disks)
        if self._grown is None:  # the merged zones grown by the hair, once
            parts = np.array([g for g in getattr(self.union, "geoms", [self.union])],
                             dtype=object)
            grown = shapely.buffer(parts, 100 * self._tol, join_style="mitre")
            self._grown = (grown, shapely.STRtree(grown))
        grown, tree = self._grown
        near_zones = grown[tree.query(region)]
        if len(near_zones):
            region = region.difference(shapely.union_all(near_zones))
        if region.is_empty:
            return None
        near = shapely.ops.nearest_points(region, shapely.Point(c))[0]
        return np.array([near.x, near.y])


def _edge_table(polys) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every ring edge of the polygons as ``(x1, y1, x2, y2)`` rows, grouped by polygon
    (``zptr``: polygon ``z`` owns rows ``zptr[z]:zptr[z + 1]``), and their bounding boxes."""
    rows, zptr, boxes = [], [0], []
    for p in polys:
        for ring in (p.exterior, *p.interiors):
            xy = np.asarray(ring.coords, dtype=float)
            rows.append(np.hstack([xy[:-1], xy[1:]]))
        zptr.append(zptr[-1] + sum(len(np.asarray(r.coords)) - 1
                                   for r in (p.exterior, *p.interiors)))
        # the bounding box, then a bounding circle: centre of the box, radius to the
        # farthest vertex
        lo, hi = np.asarray(p.bounds[:2]), np.asarray(p.bounds[2:])
        c = (lo + hi) / 2
        xy = np.asarray(p.exterior.coords)
        boxes.append([*lo, *hi, *c, float(np.hypot(*(xy - c).T).max())])
    return (np.ascontiguousarray(np.vstack(rows)), np.asarray(zptr, dtype=np.int64),
            np.asarray(boxes, dtype=float).reshape(-1, 7))


@numba.njit(cache=True)
def _strictly_inside(mx, my, E, lo, hi, tol):
    """Is ``(mx, my)`` in the polygon of edges ``E[lo:hi]`` and farther than ``tol`` from its
    boundary?  Crossing number over every ring (holes included)."""
    inside = False
    for e in range(lo, hi):
        ax, ay, bx, by = E[e, 0], E[e, 1], E[e, 2], E[e, 3]
        ex, ey = bx - ax, by - ay
        l2 = ex * ex + ey * ey
        t = 0.0 if l2 == 0 else ((mx - ax) * ex + (my - ay) * ey) / l2
        t = min(1.0, max(0.0, t))
        cx, cy = ax + t * ex - mx, ay + t * ey - my
        if cx * cx + cy * cy <= tol * tol:
            return False  # on the boundary
        if (ay > my) != (by > my):
            xs = ax + (my - ay) * ex / ey
            if xs > mx:
                inside = not inside
    return inside


@numba.njit(cache=True)
def _first_entered(P, Q, E, zptr, bbox, tol):
    """For each segment ``P[s] -> Q[s]``, the first polygon whose interior it enters (-1 for
    none).  It enters when it properly crosses an edge (each edge's ends strictly on both
    sides of the segment and the segment's strictly on both sides of the edge, beyond
    ``tol``), or when a stretch of it between the polygon's vertices that lie on it has its
    midpoint strictly inside (a diagonal, a pass through a vertex, a segment wholly
    inside).  Touching the boundary is not entering."""
    out = np.full(len(P), -1, np.int64)
    ts = np.empty(_most(zptr) + 2)
    for s in range(len(P)):
        out[s] = _enters(P[s, 0], P[s, 1], Q[s, 0], Q[s, 1], E, zptr, bbox, tol, ts)
    return out


@numba.njit(cache=True)
def _enters(px, py, qx, qy, E, zptr, bbox, tol, ts):
    """The first zone the segment ``(px, py) -> (qx, qy)`` enters, or -1
    (:func:`_first_entered`); ``ts`` is scratch space."""
    dx, dy = qx - px, qy - py
    ln = np.sqrt(dx * dx + dy * dy)
    x0, x1 = min(px, qx) - tol, max(px, qx) + tol
    y0, y1 = min(py, qy) - tol, max(py, qy) + tol
    for z in range(len(zptr) - 1):
        if bbox[z, 0] > x1 or bbox[z, 2] < x0 or bbox[z, 1] > y1 or bbox[z, 3] < y0:
            continue
        # the segment's distance to the bounding circle's centre
        cx, cy = bbox[z, 4] - px, bbox[z, 5] - py
        t = 0.0 if ln == 0 else min(1.0, max(0.0, (cx * dx + cy * dy) / (ln * ln)))
        ox, oy = cx - t * dx, cy - t * dy
        if ox * ox + oy * oy > (bbox[z, 6] + tol) ** 2:
            continue
        if not _meets_box(px, py, qx, qy, bbox[z, 0] - tol, bbox[z, 1] - tol,
                          bbox[z, 2] + tol, bbox[z, 3] + tol):
            continue
        hit = False
        touched = False  # does the segment meet an edge at all (within tol)?
        nt = 0
        for e in range(zptr[z], zptr[z + 1]):
            ax, ay, bx, by = E[e, 0], E[e, 1], E[e, 2], E[e, 3]
            ex, ey = bx - ax, by - ay
            le = np.sqrt(ex * ex + ey * ey)
            d1 = ex * (py - ay) - ey * (px - ax)
            d2 = ex * (qy - ay) - ey * (qx - ax)
            d3 = dx * (ay - py) - dy * (ax - px)
            d4 = dx * (by - py) - dy * (bx - px)
            te, ts_ = tol * le, tol * ln
            if ((d1 > te and d2 < -te) or (d1 < -te and d2 > te)) and (
                    (d3 > ts_ and d4 < -ts_) or (d3 < -ts_ and d4 > ts_)):
                hit = True
                break
            if not touched and min(d1, d2) <= te and max(d1, d2) >= -te and \
                    min(d3, d4) <= ts_ and max(d3, d4) >= -ts_:
                touched = True
            if ln > 0 and abs(d3) <= ts_:
                t = ((ax - px) * dx + (ay - py) * dy) / (ln * ln)
                if 0.0 < t < 1.0:
                    ts[nt] = t
                    nt += 1
        if not hit and not touched:
            # apart from the boundary: wholly inside or wholly outside, as its first point
            if bbox[z, 0] <= px <= bbox[z, 2] and bbox[z, 1] <= py <= bbox[z, 3]:
                hit = _strictly_inside(px, py, E, zptr[z], zptr[z + 1], tol)
        elif not hit and nt == 0:
            hit = _strictly_inside(px + 0.5 * dx, py + 0.5 * dy, E, zptr[z], zptr[z + 1], tol)
        elif not hit:
            ts[nt] = 0.0
            ts[nt + 1] = 1.0
            piece = np.sort(ts[:nt + 2])
            for i in range(nt + 1):
                if i > 0 and piece[i + 1] - piece[i] <= 0.0:
                    continue
                tm = 0.5 * (piece[i] + piece[i + 1])
                if _strictly_inside(px + tm * dx, py + tm * dy, E, zptr[z], zptr[z + 1],
                                    tol):
                    hit = True
                    break
        if hit:
            return z
    return -1


@numba.njit(cache=True)
def _min_plus(a, b):
    """``out[i, j] = min_k a[i, k] + b[k, j]``, skipping the infinite ``a[i, k]``."""
    n, m = a.shape[0], b.shape[1]
    out = np.full((n, m), np.inf)
    for i in range(n):
        for k in range(a.shape[1]):
            x = a[i, k]
            if x == np.inf:
                continue
            for j in range(m):
                v = x + b[k, j]
                if v < out[i, j]:
                    out[i, j] = v
    return out


@numba.njit(cache=True)
def _via(D, hit, reach, see, sym):
    """``D[i, j] = min_v reach[i, v] + see[j, v]`` where ``hit[i, j]`` (and ``D[j, i]`` too
    when ``sym``)."""
    nv = reach.shape[1]
    for i in range(D.shape[0]):
        for j in range(D.shape[1]):
            if hit[i, j]:
                best = np.inf
                for v in range(nv):
                    x = reach[i, v] + see[j, v]
                    if x < best:
                        best = x
                D[i, j] = best
                if sym:
                    D[j, i] = best


@numba.njit(cache=True)
def _blocked_matrix(A, B, sym, E, zptr, bbox, tol):
    """``hit[i, j]``: the segment ``A[i] -> B[j]`` enters a zone (only ``i < j`` when
    ``sym``, the rest False)."""
    hit = np.zeros((len(A), len(B)), np.bool_)
    ts = np.empty(_most(zptr) + 2)
    for i in range(len(A)):
        for j in range(i + 1 if sym else 0, len(B)):
            hit[i, j] = _enters(A[i, 0], A[i, 1], B[j, 0], B[j, 1], E, zptr, bbox, tol,
                                ts) >= 0
    return hit


@numba.njit(cache=True)
def _most(zptr):
    most = 0
    for z in range(len(zptr) - 1):
        most = max(most, zptr[z + 1] - zptr[z])
    return most


@numba.njit(cache=True)
def _meets_box(px, py, qx, qy, x0, y0, x1, y1):
    """Does the segment meet the box (Liang-Barsky clipping)?"""
    t0, t1 = 0.0, 1.0
    dx, dy = qx - px, qy - py
    for p, q in ((-dx, px - x0), (dx, x1 - px), (-dy, py - y0), (dy, y1 - py)):
        if p == 0.0:
            if q < 0.0:
                return False
        else:
            r = q / p
            if p < 0.0:
                if r > t1:
                    return False
                t0 = max(t0, r)
            else:
                if r < t0:
                    return False
                t1 = min(t1, r)
    return True


def admissible_cover(zones: Zones, pois, radius, centres, assignment
                     ) -> tuple[np.ndarray, np.ndarray]:
    """A cover with no centre inside a zone: ``(centres, assignment)``.

    Each centre inside a zone moves to the nearest point outside the zones that is
    still within ``radius`` (one number, or one per POI) of every POI assigned to it
    (:meth:`Zones.admissible`);
    when there is none, its POIs are split greedily among new centres, each at the
    admissible point nearest to its first POI.  Centres outside the zones stay
    exactly where they are, so a cover that honours the zones is returned unchanged.

    Raises
    ------
    ValueError
        When a POI has no admissible point within ``radius`` (the instance's check
        refuses such POIs first).
    """
    pois = np.asarray(pois, dtype=float).reshape(-1, 2)
    radii = np.broadcast_to(np.asarray(radius, dtype=float), (len(pois),))
    centres = np.array(centres, dtype=float).reshape(-1, 2)
    assignment = np.array(assignment, dtype=np.intp)
    bad = np.flatnonzero(zones.inside(centres))
    extra: list[np.ndarray] = []
    for j in bad:
        group = np.flatnonzero(assignment == j)
        x = zones.admissible(centres[j], pois[group], radii[group])
        if x is not None:
            centres[j] = x
            continue
        left = list(group)
        first = True
        while left:
            p = left[0]
            x = zones.admissible(pois[p], pois[[p]], radii[[p]])
            if x is None:
                raise ValueError(f"POI {p} ({pois[p, 0]:.6g}, {pois[p, 1]:.6g}) has no point "
                                 f"within r = {radii[p]:g} outside the zones")
            close = [q for q in left if np.hypot(*(pois[q] - x)) <= radii[q] * (1 - 1e-9)]
            close = close or [p]
            if first:
                centres[j] = x
                first = False
            else:
                extra.append(x)
                assignment[close] = len(centres) + len(extra) - 1
            left = [q for q in left if q not in close]
    if extra:
        centres = np.vstack([centres, extra])
    return centres, assignment


# ------------------------------------------------------------------ zone files

def read_zones(path) -> list[Polygon]:
    """The polygons of a zone file: GeoJSON (a FeatureCollection, Feature or geometry of
    Polygon / MultiPolygon; ``.geojson``, ``.json``), KML (every ``<Polygon>``, ``.kml``)
    or WKT (one geometry per line, or a GEOMETRYCOLLECTION / MULTIPOLYGON; any other
    extension).  Coordinates as written (longitude, latitude for GeoJSON and KML).

    Raises
    ------
    tourplan.FormatError
        Naming the file and what is wrong (no polygon, another geometry, bad syntax).
    """
    import json
    from pathlib import Path

    from .errors import FormatError

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise FormatError(f"{path}: cannot read the zones file ({exc})") from None
    head = text.lstrip()[:1]
    suffix = path.suffix.lower()
    try:
        if suffix in (".geojson", ".json") or head == "{":
            try:
                data = json.loads(text)
            except json.JSONDecodeError as exc:
                raise FormatError(f"{path}: not valid JSON ({exc})") from None
            geoms = _geojson_geometries(data, str(path))
        elif suffix == ".kml" or head == "<":
            geoms = _kml_polygons(text, str(path))
        else:
            geoms = []
            for line_no, line in enumerate(text.splitlines(), 1):
                if line.strip() and not line.lstrip().startswith("#"):
                    try:
                        geoms.append(shapely.from_wkt(line.strip()))
                    except shapely.errors.GEOSException as exc:
                        raise FormatError(f"{path}, line {line_no}: not WKT ({exc})") from None
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, FormatError):
            raise
        raise FormatError(f"{path}: malformed zones ({exc})") from None
    polys: list[Polygon] = []
    for t, g in enumerate(geoms):
        parts = getattr(g, "geoms", [g])
        for p in parts:
            if not isinstance(p, Polygon):
                raise FormatError(f"{path}: geometry {t} is a {p.geom_type}, not a Polygon "
                                  f"or MultiPolygon")
            polys.append(p)
    if not polys:
        raise FormatError(f"{path}: no Polygon in the zones file")
    return polys


def _geojson_geometries(data, where: str) -> list:
    from .errors import FormatError

    if not isinstance(data, dict):
        raise FormatError(f"{where}: a GeoJSON object must be a JSON object")
    kind = data.get("type")
    if kind == "FeatureCollection":
        return [g for f in data.get("features", []) for g in _geojson_geometries(f, where)]
    if kind == "Feature":
        return [] if data.get("geometry") is None else _geojson_geometries(data["geometry"],
                                                                           where)
    if kind == "GeometryCollection":
        return [g for x in data.get("geometries", []) for g in _geojson_geometries(x, where)]
    if kind in ("Polygon", "MultiPolygon"):
        return [shapely.geometry.shape(data)]
    raise FormatError(f"{where}: GeoJSON {kind!r} is not a Polygon or MultiPolygon")


def _kml_polygons(text: str, where: str) -> list[Polygon]:
    import xml.etree.ElementTree as ET

    from .errors import FormatError

    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise FormatError(f"{where}: not valid KML ({exc})") from None

    def local(el) -> str:
        return el.tag.rsplit("}", 1)[-1]

    def ring(el) -> np.ndarray:
        coords = next((c for c in el.iter() if local(c) == "coordinates"), None)
        if coords is None or not (coords.text or "").strip():
            raise FormatError(f"{where}: a KML ring has no <coordinates>")
        pts = [tuple(float(v) for v in t.split(",")[:2]) for t in coords.text.split()]
        return np.array(pts, dtype=float)

    out = []
    for poly in (e for e in root.iter() if local(e) == "Polygon"):
        outer = [ring(b) for b in poly if local(b) == "outerBoundaryIs"]
        inner = [ring(b) for b in poly if local(b) == "innerBoundaryIs"]
        if not outer:
            raise FormatError(f"{where}: a KML Polygon has no <outerBoundaryIs>")
        out.append(Polygon(outer[0], inner))
    return out


# ------------------------------------------------------------------ the travel metric

def travel(inst, A, B=None) -> np.ndarray:
    """Travel distances between the rows of ``A`` and ``B`` (``A`` with itself when None)
    for ``inst``: Euclidean (:func:`~tourplan.geometry.distance_matrix`, as without zones)
    when it has no zones, else around them."""
    zones = getattr(inst, "zones", None)
    if zones is None:
        return distance_matrix(A) if B is None else distance_matrix(A, B)
    return zones.matrix(A, B)


def travel_pairs(inst, P, Q) -> np.ndarray:
    """Travel distance from ``P[i]`` to ``Q[i]`` for ``inst`` (``(k,)``)."""
    zones = getattr(inst, "zones", None)
    P = np.asarray(P, dtype=float)
    Q = np.asarray(Q, dtype=float)
    if zones is None:
        return np.hypot(*(P - Q).reshape(-1, 2).T)
    return zones.pairs(P, Q)


def expand_route(inst, route):
    """The route flown around ``inst``'s zones (:meth:`Zones.expand`); unchanged without."""
    zones = getattr(inst, "zones", None)
    return route if zones is None else zones.expand(route)
