"""An independent replay of a plan's route under an energy model.

:func:`simulate` never trusts the planner: it recomputes every distance from
the route's coordinates and the instance, and checks the route's structure
(closed at the start, every service location visited once, every POI within
``r`` of a visited location, station waypoints at real stations) before it
replays the energy.

The energy replay is the model's own (:meth:`tourplan.models.EnergyModel.replay`,
one implementation for every model of :data:`tourplan.models.MODELS`): the leg
model checks every straight segment against ``B``, the battery model the
distance flown between two charges against the usable budget.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .geometry import MAX_COORD, coordinate_scale, coverage_tolerance
from .models import MODELS, EnergyModel
from .route import Kind

__all__ = ["Simulation", "simulate"]


@dataclass(frozen=True, eq=False)
class Simulation:
    """What a replay of a route found.

    Attributes
    ----------
    feasible
        True when the route is structurally valid and satisfies ``model``.
    model
        The energy model replayed (``"leg"`` or ``"battery"``).
    max_segment
        Longest straight segment between consecutive waypoints.
    max_between_charges
        Most energy spent between two charges, where the model recharges
        (:meth:`~tourplan.models.EnergyModel.recharges`: every waypoint in the
        leg model, so this is ``max_segment``; stations, and a mid-route
        ``start`` waypoint when ``depot_charges``, in the battery model).
    deficit
        ``max_between_charges`` minus what one charge may spend under ``model``
        (``B`` in the leg model, ``usable_budget`` in the battery model) when it
        exceeds the slack ``1e-9 B``, else 0 (so ``feasible == (deficit == 0)``
        for a structurally valid route).
    length
        Total distance travelled.
    soc
        State of charge on arrival at each waypoint under ``model``, before any recharge
        (it may go negative on infeasible routes).
    problems
        Human-readable reasons for infeasibility (empty when feasible).
    """

    feasible: bool
    model: str
    max_segment: float
    max_between_charges: float
    deficit: float
    length: float
    soc: np.ndarray
    problems: tuple[str, ...] = ()

    def __repr__(self) -> str:
        # one line: the verdict and the numbers, not the state-of-charge array
        return (f"Simulation({self.model}, {'feasible' if self.feasible else 'INFEASIBLE'}, "
                f"length {self.length:.6g}, max segment {self.max_segment:.6g}, max between "
                f"charges {float(self.max_between_charges):.6g}, deficit {self.deficit:.6g}, "
                f"{len(self.soc)} waypoints, {len(self.problems)} problem(s))")

    def __str__(self) -> str:
        verdict = "feasible" if self.feasible else "INFEASIBLE"
        return (f"{self.model} model: {verdict}; length {self.length:.2f}, longest segment "
                f"{self.max_segment:.3f}, most between charges {self.max_between_charges:.3f}, "
                f"deficit {self.deficit:.3f}"
                + "".join(f"\n  - {p}" for p in self.problems))


def simulate(plan, model: str | EnergyModel | None = None, *, instance=None) -> Simulation:
    """Replay ``plan.route`` and check it under an energy model.

    Parameters
    ----------
    plan
        A :class:`~tourplan.plan.Plan` (anything with ``instance``, ``locations``,
        ``route`` and ``length``; ``order`` and ``assignment`` are checked too
        where present).
    model
        A model of :data:`tourplan.models.MODELS` or its name (``"leg"``,
        ``"battery"``); default the plan's own ``energy_model``.
    instance
        An instance the caller trusts.  The plan is then checked against it, not
        against the plan's own copy, and every difference between the two is
        reported as a problem (a plan file edited to raise its budget fails).

    Returns
    -------
    Simulation
    """
    energy_model = MODELS.get(plan.energy_model if model is None else model)
    model = energy_model.name
    problems: list[str] = []
    if instance is not None:
        problems += _differences(plan.instance, instance)
        plan = _Trusted(plan, instance)
    inst = plan.instance
    route = plan.route
    bad = _numbers(plan)
    if bad:
        # NaN compares false with everything, so no later check could be trusted:
        # report the numbers and nothing else
        return Simulation(feasible=False, model=model, max_segment=float("nan"),
                          max_between_charges=float("nan"), deficit=float("nan"),
                          length=float("nan"), soc=np.full(len(route or ()), np.nan),
                          problems=tuple(problems + bad))
    if len(route) < 2:
        problems.append(f"the route has {len(route)} waypoint(s); it must leave s and return")
    pts = route.points
    seg = route.segments() if len(route) >= 2 else np.zeros(0)
    length = float(seg.sum())
    problems += _structure(plan, pts, length)
    problems += _results(plan, length)

    rep = energy_model.replay(inst, route, seg)
    max_segment = float(seg.max()) if len(seg) else 0.0
    if rep.deficit > 0:
        problems.append(energy_model.problem(inst, route, rep))
    deficit, worst, soc = rep.deficit, rep.worst, rep.soc
    return Simulation(feasible=not problems, model=model, max_segment=max_segment,
                      max_between_charges=worst, deficit=deficit, length=length, soc=soc,
                      problems=tuple(problems))


def _numbers(plan) -> list[str]:
    """Every number the plan holds must be a finite number in the resolved range."""
    out: list[str] = []
    route = getattr(plan, "route", None)
    if route is None or not hasattr(route, "points"):
        return ["the plan has no route"]
    arrays = {"route waypoint": route.points,
              "location": getattr(plan, "locations", None)}
    for what, arr in arrays.items():
        if arr is None:
            out.append(f"the plan has no {what}s")
            continue
        arr = np.asarray(arr, dtype=float).reshape(-1, 2)
        fin = np.isfinite(arr).all(axis=1)
        if not fin.all():
            i = int(np.flatnonzero(~fin)[0])
            out.append(f"{what} {i} has non-finite coordinates {tuple(arr[i].tolist())}")
        elif len(arr) and np.abs(arr).max() > MAX_COORD:
            i = int(np.argmax(np.abs(arr).max(axis=1)))
            out.append(f"{what} {i} has coordinates out of range {tuple(arr[i].tolist())}")
    length = getattr(plan, "length", None)
    try:
        ok = length is not None and not isinstance(length, bool) and np.isfinite(float(length))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        out.append(f"the plan's length {length!r} is not a finite number")
    for stage, res in (getattr(plan, "results", None) or {}).items():
        for field in ("cost", "bound"):
            v = getattr(res, field, None)
            if v is None:
                continue
            try:
                fv = float(v)
            except (TypeError, ValueError):
                fv = float("nan")
            if isinstance(v, bool) or not np.isfinite(fv):
                out.append(f"the {stage} stage's {field} {v!r} is not a finite number")
    return out


def _results(plan, length: float) -> list[str]:
    """The stage results a plan carries must agree with its state and with each other."""
    out: list[str] = []
    results = getattr(plan, "results", None) or {}
    tol = 1e-9 * max(1.0, abs(length))
    for stage, res in results.items():
        cost, bound = getattr(res, "cost", None), getattr(res, "bound", None)
        if cost is not None and cost < 0:
            out.append(f"the {stage} stage claims a negative cost {cost!r}")
        if cost is not None and bound is not None and \
                float(bound) > cost + 1e-9 * max(1.0, abs(cost)):
            out.append(f"the {stage} stage claims bound {float(bound)!r} above its cost {cost!r}")
    energy = results.get("energy")
    if energy is not None:
        if abs(energy.cost - length) > tol:
            out.append(f"the energy stage claims length {energy.cost:.9g}, the route is "
                       f"{length:.9g} long")
        legs = np.asarray(energy.legs, dtype=float)
        if len(legs) and (abs(legs.sum() - length) > tol or (legs < 0).any()):
            out.append(f"the energy stage's legs sum to {legs.sum():.9g}, the route is "
                       f"{length:.9g} long")
        er = energy.route
        if er is not None and (len(er) != len(plan.route)
                               or not np.array_equal(er.points, plan.route.points)
                               or not np.array_equal(er.codes, plan.route.codes)
                               or not np.array_equal(er.indices, plan.route.indices)):
            out.append("the energy stage's route differs from the plan's route")
        if energy.order is not None and not _same(energy.order, plan.order):
            out.append("the energy stage chose another order than the plan's order")
    cover = results.get("cover")
    moved = "relocate" in results
    if cover is not None:
        centres = np.asarray(cover.centres, dtype=float).reshape(-1, 2)
        radius = getattr(cover, "radius", None)
        # NaN is CoverResult's "not given" (a custom method may leave it out)
        if radius is not None and not np.isnan(radius) and radius != plan.instance.radius:
            out.append(f"the cover stage was computed for radius {radius!r}, the instance's "
                       f"is {plan.instance.radius!r}")
        if cover.cost != len(centres):
            out.append(f"the cover stage claims {cover.cost!r} locations but holds "
                       f"{len(centres)}")
        if not moved and not _same(centres, plan.locations):
            out.append("the cover stage's centres differ from the plan's locations")
        if not moved and getattr(plan, "assignment", None) is not None and \
                not _same(cover.assignment, plan.assignment):
            out.append("the cover stage's assignment differs from the plan's assignment")
    tour = results.get("tour")
    if tour is not None and tour.order is not None:
        order = np.asarray(tour.order)
        pts = plan.points if hasattr(plan, "points") else None
        if pts is not None and order.ndim == 1 and len(order) == len(pts) + 1 and \
                order.min() >= 0 and order.max() < len(pts) and not moved:
            cost = float(np.hypot(*np.diff(pts[order], axis=0).T).sum())
            if abs(cost - tour.cost) > 1e-9 * max(1.0, cost):
                out.append(f"the tour stage claims cost {tour.cost:.9g}, its order is "
                           f"{cost:.9g} long")
            if (energy is None or energy.order is None) and not _same(order, plan.order):
                out.append("the tour stage's order differs from the plan's order")
        elif not moved:
            out.append("the tour stage's order is not a closed tour over the plan's points")
    return out


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.array_equal(a, b)


class _Trusted:
    """A view of ``plan`` with its instance replaced by a trusted one."""

    def __init__(self, plan, instance):
        self._plan = plan
        self.instance = instance

    def __getattr__(self, name):
        return getattr(self._plan, name)


def _differences(claimed, trusted) -> list[str]:
    """The fields in which a plan's instance differs from the trusted one."""
    out = []
    for field in ("radius", "budget", "reserve", "depot_charges"):
        a, b = getattr(claimed, field, None), getattr(trusted, field, None)
        if a != b:
            out.append(f"the plan's instance has {field} = {a!r}, the trusted instance {b!r}")
    for field in ("pois", "stations", "start"):
        a, b = np.asarray(getattr(claimed, field)), np.asarray(getattr(trusted, field))
        if a.shape != b.shape or not np.array_equal(a, b):
            out.append(f"the plan's instance has other {field} than the trusted instance")
    return out


def _order_problems(order, route, m: int) -> list[str]:
    """The plan's order must be one closed tour over 0..m and the order the route serves."""
    order = np.asarray(order)
    if not (order.ndim == 1 and len(order) == m + 2 and order[0] == 0 and order[-1] == 0
            and np.array_equal(np.sort(order[:-1]), np.arange(m + 1))):
        return [f"the plan's order is not a closed tour over the start and its {m} locations"]
    served = route.indices[route.mask(Kind.SERVICE)]
    if not np.array_equal(served, order[1:-1] - 1):
        t = int(np.argmax(served != order[1:-1] - 1)) if len(served) == m else 0
        return [f"the route serves the locations in another order than the plan's order "
                f"(first difference at visit {t})"]
    return []


def _wp(route, t: int) -> str:
    w = route[t]
    return f"{w.kind.value} {w.index} ({w.x:.6g}, {w.y:.6g})"


def _structure(plan, pts: np.ndarray, length: float) -> list[str]:
    """Structural checks that do not depend on the energy model."""
    inst = plan.instance
    route = plan.route
    out: list[str] = []
    if not len(route):
        return out
    scale = coordinate_scale(pts, inst.pois)
    close = 64 * np.finfo(float).eps * max(scale, 1.0)
    for t in (0, len(route) - 1):
        w = route[t]
        if w.kind is not Kind.START or np.hypot(w.x - inst.start[0], w.y - inst.start[1]) > close:
            out.append(f"the route must {'start' if t == 0 else 'end'} at s, "
                       f"but waypoint {t} is {_wp(route, t)}")
    mid = np.flatnonzero(route.mask(Kind.START))
    if len(mid):
        off = np.hypot(*(pts[mid] - inst.start).T)
        if (off > close).any():
            t = int(mid[np.argmax(off)])
            out.append(f"waypoint {t} claims to be the start but is {off.max():.3g} away from s")
    locs = np.asarray(plan.locations).reshape(-1, 2)
    svc = np.flatnonzero(route.mask(Kind.SERVICE))
    idx = route.indices[svc]
    bad = (idx < 0) | (idx >= len(locs))
    if bad.any():
        out.append(f"waypoint {int(svc[bad][0])} names service location {int(idx[bad][0])}, "
                   f"but there are {len(locs)}")
        svc, idx = svc[~bad], idx[~bad]
    counts = np.bincount(idx, minlength=len(locs))
    if (counts == 0).any():
        missing = np.flatnonzero(counts == 0)
        out.append(f"{len(missing)} service location(s) never visited, first: location "
                   f"{int(missing[0])} {tuple(np.round(locs[missing[0]], 6))}")
    if (counts > 1).any():
        out.append(f"service location {int(np.flatnonzero(counts > 1)[0])} visited "
                   f"{int(counts.max())} times")
    if len(svc):
        off = np.hypot(*(pts[svc] - locs[idx]).T)
        if (off > close).any():
            t = int(svc[np.argmax(off)])
            out.append(f"waypoint {t} claims to be service location {int(route.indices[t])} "
                       f"but is {off.max():.3g} away from it")
    sta = np.flatnonzero(route.mask(Kind.STATION))
    if len(sta):
        sidx = route.indices[sta]
        if inst.k == 0 or sidx.min() < 0 or sidx.max() >= inst.k:
            out.append(f"a station waypoint names station {int(sidx.max())}, but the instance "
                       f"has {inst.k}")
        else:
            off = np.hypot(*(pts[sta] - inst.stations[sidx]).T)
            if (off > close).any():
                t = int(sta[np.argmax(off)])
                out.append(f"waypoint {t} claims to be station {int(route.indices[t])} but is "
                           f"{off.max():.3g} away from it")
    visited = pts[svc] if len(svc) else np.empty((0, 2))
    if len(visited) == 0:
        out.append(f"no service location is visited, so none of the {inst.n} POIs is served")
    else:
        dist, _ = cKDTree(visited).query(inst.pois)
        lim = inst.radius + coverage_tolerance(inst.radius, scale)
        unserved = np.flatnonzero(dist > lim)
        if len(unserved):
            i = int(unserved[0])
            out.append(f"{len(unserved)} POI(s) not within r = {inst.radius:g} of a visited "
                       f"location, first: POI {i} {tuple(np.round(inst.pois[i], 6))} at "
                       f"{dist[i]:.6g}")
    order = getattr(plan, "order", None)
    if order is not None:
        out += _order_problems(order, route, len(locs))
    assignment = getattr(plan, "assignment", None)
    if assignment is not None and len(locs):
        a = np.asarray(assignment)
        if a.shape != (inst.n,) or a.min() < 0 or a.max() >= len(locs):
            out.append(f"the plan's assignment does not map the {inst.n} POIs to its "
                       f"{len(locs)} locations")
        else:
            off = np.hypot(*(inst.pois - locs[a]).T)
            lim = inst.radius + coverage_tolerance(inst.radius, scale)
            if (off > lim).any():
                i = int(np.argmax(off))
                out.append(f"POI {i} is assigned to location {int(a[i])}, {off[i]:.6g} away, "
                           f"more than r = {inst.radius:g}")
    if not np.isfinite(plan.length) or abs(length - plan.length) > 1e-9 * max(1.0, length):
        out.append(f"the plan claims length {plan.length:.9g} but its route is {length:.9g} long")
    return out
