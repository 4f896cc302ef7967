"""An independent replay of a plan's route under an energy model.

:func:`simulate` never trusts the planner: it recomputes every distance from
the route's coordinates and the instance, and checks the route's structure
(closed at the start, every service location visited once, every POI within
``r`` of a visited location, station waypoints at real stations) before it
replays the energy.

Every tolerance comes from the (trusted) instance: its coordinate scale
(:func:`~tourplan.geometry.instance_scale`), radius and budget, never from the
plan's own waypoints, so a far-away waypoint is just a long segment.  Each
claim it checks is named in :data:`CLAIMS` and reported in
:attr:`Simulation.verified`; :func:`simulate_route` is the same replay for a
route without a plan (the energy stage's check uses it).

The energy replay is the model's own (:meth:`tourplan.models.EnergyModel.replay`,
one implementation for every model of :data:`tourplan.models.MODELS`): the leg
model checks every straight segment against ``B``, the battery model the
distance flown between two charges against the usable budget.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .checks import is_closed_order, is_finite_number, length_tolerance, uncovered
from .geometry import (
    MAX_COORD,
    coverage_tolerance,
    instance_scale,
    position_tolerance,
    radius_text,
)
from .models import MODELS, EnergyModel
from .route import Kind, Route

__all__ = ["Simulation", "simulate", "simulate_route", "flown_legs", "CLAIMS"]

CLAIMS = {
    "numbers": "every number finite and in range",
    "instance": "the plan's instance is the trusted one",
    "route": "closed at s, every location visited once in the plan's order, real stations",
    "coverage": "every POI within r of a visited location (and of its assigned one)",
    "length": "the claimed lengths are the route's",
    "legs": "each leg's claimed length is the distance flown between its two visits",
    "stages": "the stage results agree with the plan (centres, orders, costs, bound <= cost)",
    "energy": "the route satisfies the energy model",
    "zones": "no straight segment enters a no-fly zone (true at once without zones)",
}
"""What :func:`simulate` verifies, by the key of :attr:`Simulation.verified`."""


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
    duration
        Seconds of the mission under a model with time (flight, service and
        charging, :meth:`~tourplan.models.TimeModel.timing`), else None.
    verified
        For each claim of :data:`CLAIMS` the replay checked, True when it holds and
        False when it does not (a claim it could not check is absent: ``"instance"``
        without a trusted instance, ``"legs"`` without claimed legs, ``"stages"``
        without stage results, and everything after ``"numbers"`` when a number
        is not finite).  Statuses, bounds and optimality claims are never
        verified here (see :func:`tourplan.bounds.check_bounds`).
    """

    feasible: bool
    model: str
    max_segment: float
    max_between_charges: float
    deficit: float
    length: float
    soc: np.ndarray
    problems: tuple[str, ...] = ()
    verified: dict = field(default_factory=dict)
    duration: float | None = None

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
                + ("" if self.duration is None else f", duration {self.duration:.1f} s")
                + "".join(f"\n  - {p}" for p in self.problems))


def simulate(plan, model: str | EnergyModel | None = None, *, instance=None) -> Simulation:
    """Replay ``plan.route`` and check it under an energy model.

    Parameters
    ----------
    plan
        A :class:`~tourplan.plan.Plan` (anything with ``instance``, ``locations``,
        ``route`` and ``length``; ``order``, ``assignment`` and the stage
        ``results`` are checked too where present).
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
        Its :attr:`~Simulation.verified` says which claims were checked.

    Notes
    -----
    Every tolerance comes from the instance (trusted when ``instance`` is
    given): its coordinate scale, radius and budget, never the plan's own
    coordinates (:func:`~tourplan.geometry.instance_scale`).
    """
    energy_model = MODELS.get(plan.energy_model if model is None else model)
    checks: dict[str, list[str]] = {}
    inst = plan.instance
    if instance is not None:
        checks["instance"] = _differences(plan.instance, instance)
        inst = instance
    results = getattr(plan, "results", None) or {}
    energy = results.get("energy")
    legs = None if energy is None else getattr(energy, "legs", None)
    return _replay(inst, getattr(plan, "locations", None), getattr(plan, "order", None),
                   getattr(plan, "route", None), getattr(plan, "length", None), energy_model,
                   getattr(plan, "assignment", None), legs, results, checks, claimed=True)


def simulate_route(inst, locations, order, route: Route, length: float | None = None,
                   model: str | EnergyModel = "leg", assignment=None, *,
                   legs=None) -> Simulation:
    """Replay a route through ``locations`` under ``model``: the simulator without a plan.

    The same checks as :func:`simulate` (which calls it), for callers that hold a
    route but no :class:`~tourplan.plan.Plan` (an energy method's result, a
    report's exact route): structure, coverage of ``inst.pois``, the claimed
    ``length`` and ``legs``, and the energy model.

    Parameters
    ----------
    inst
        The (trusted) instance.
    locations
        ``(m, 2)`` service locations (the route's service indices point here).
    order
        The closed order flown over ``0..m`` (0 the start), or None to skip the
        order check.
    route
        The route to replay.
    length
        The claimed total length (None: not checked).
    model
        A model of :data:`tourplan.models.MODELS` or its name.
    assignment
        ``(n,)`` location of each POI, checked when given.
    legs
        Claimed length of each leg between consecutive visits of ``order``
        (``m + 1`` legs), each checked against the distance flown when given.

    Returns
    -------
    Simulation
    """
    return _replay(inst, locations, order, route, length, MODELS.get(model), assignment, legs,
                   {}, {}, claimed=length is not None)


def flown_legs(route: Route) -> np.ndarray:
    """Distance flown between consecutive tour visits of ``route``: from ``s`` to the first
    service waypoint, between consecutive service waypoints, and from the last one back
    to the end (station stops and mid-route passes through ``s`` inside a leg count in it)."""
    if len(route) < 2:
        return np.zeros(0)
    cum = np.concatenate([[0.0], np.cumsum(route.segments())])
    ends = np.concatenate([[0], np.flatnonzero(route.mask(Kind.SERVICE)), [len(route) - 1]])
    return np.diff(cum[ends])


def _replay(inst, locations, order, route, length, energy_model: EnergyModel, assignment, legs,
            results: dict, checks: dict, *, claimed: bool) -> Simulation:
    """The replay behind :func:`simulate` and :func:`simulate_route`; ``checks`` holds the
    problems found so far by claim (``"instance"``)."""
    model = energy_model.name
    bad = _numbers(route, locations, length if claimed else 0.0, legs, results)
    checks["numbers"] = bad
    if bad:
        # NaN compares false with everything, so no later check could be trusted:
        # report the numbers and nothing else
        problems = [p for msgs in checks.values() for p in msgs]
        w = len(route) if hasattr(route, "__len__") else 0
        return Simulation(feasible=False, model=model, max_segment=float("nan"),
                          max_between_charges=float("nan"), deficit=float("nan"),
                          length=float("nan"), soc=np.full(w, np.nan),
                          problems=tuple(problems),
                          verified={k: not v for k, v in checks.items()})
    locs = np.asarray(locations, dtype=float).reshape(-1, 2)
    seg = route.segments() if len(route) >= 2 else np.zeros(0)
    flown = float(seg.sum())
    checks["route"] = _structure(inst, route, locs, order)
    checks["coverage"] = _coverage(inst, route, locs, assignment)
    if energy_model.per_segment:
        checks["coverage"] += _idle(inst, route, assignment)
    lengths = []
    if claimed and abs(flown - length) > length_tolerance(inst.budget, flown):
        lengths.append(f"the plan claims length {length:.9g} but its route is {flown:.9g} long")
    energy = results.get("energy")
    if energy is not None and abs(energy.cost - flown) > length_tolerance(inst.budget, flown):
        lengths.append(f"the energy stage claims length {energy.cost:.9g}, the route is "
                       f"{flown:.9g} long")
    if claimed or energy is not None:
        checks["length"] = lengths
    if legs is not None:
        checks["legs"] = _legs(inst, route, legs)
    if results:
        checks["stages"] = _results(inst, results, route, locs, order, assignment)
    checks["zones"] = _zones(inst, route)
    rep = energy_model.replay(inst, route, seg)
    checks["energy"] = [energy_model.problem(inst, route, rep)] if rep.deficit > 0 else []
    problems = [p for msgs in checks.values() for p in msgs]
    clock = energy_model.timing(inst, route, seg)
    return Simulation(feasible=not problems, model=model,
                      max_segment=float(seg.max()) if len(seg) else 0.0,
                      max_between_charges=rep.worst, deficit=rep.deficit, length=flown,
                      soc=rep.soc, problems=tuple(problems),
                      verified={k: not v for k, v in checks.items()},
                      duration=None if clock is None else clock.duration)


def _numbers(route, locations, length, legs, results) -> list[str]:
    """Every number the plan holds must be a finite number in the resolved range."""
    if route is None or not hasattr(route, "points"):
        return ["the plan has no route"]
    out: list[str] = []
    for what, arr in (("route waypoint", route.points), ("location", locations)):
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
    if not is_finite_number(length):
        out.append(f"the plan's length {length!r} is not a finite number")
    if legs is not None:
        arr = np.asarray(legs, dtype=float)
        if arr.ndim != 1 or not np.isfinite(arr).all():
            out.append("the energy stage's legs are not a list of finite numbers")
    for stage, res in results.items():
        for name in ("cost", "bound"):
            v = getattr(res, name, None)
            # a stage of a plan has a solution, so its cost is required; a bound is optional
            if (v is not None or name == "cost") and not is_finite_number(v):
                out.append(f"the {stage} stage's {name} {v!r} is not a finite number")
    return out


def _legs(inst, route: Route, legs) -> list[str]:
    """Each claimed leg must be the distance the route flies between its two visits."""
    claimed = np.asarray(legs, dtype=float).reshape(-1)
    flown = flown_legs(route)
    if len(claimed) != len(flown):
        return [f"the energy stage claims {len(claimed)} leg(s), the route flies {len(flown)} "
                f"between its {len(flown) - 1 if len(flown) else 0} service visits and s"]
    tol = length_tolerance(inst.budget, flown)
    off = np.abs(claimed - flown)
    wrong = np.flatnonzero(~(off <= tol))
    if not len(wrong):
        return []
    j = int(wrong[np.argmax(off[wrong])])
    return [f"{len(wrong)} leg length(s) differ from the distance flown, worst: leg {j} is "
            f"claimed {claimed[j]:.9g} long, the route flies {flown[j]:.9g}"]


def _results(inst, results: dict, route: Route, locs: np.ndarray, order,
             assignment) -> list[str]:
    """The stage results a plan carries must agree with its state and with each other."""
    out: list[str] = []
    for stage, res in results.items():
        cost, bound = getattr(res, "cost", None), getattr(res, "bound", None)
        if cost is not None and cost < 0:
            out.append(f"the {stage} stage claims a negative cost {cost!r}")
        if cost is not None and bound is not None and \
                float(bound) > cost + 1e-9 * max(1.0, abs(cost)):
            out.append(f"the {stage} stage claims bound {float(bound)!r} above its cost {cost!r}")
    energy = results.get("energy")
    if energy is not None:
        er = energy.route
        if er is not None and (len(er) != len(route)
                               or not np.array_equal(er.points, route.points)
                               or not np.array_equal(er.codes, route.codes)
                               or not np.array_equal(er.indices, route.indices)):
            out.append("the energy stage's route differs from the plan's route")
        if energy.order is not None and not _same(energy.order, order):
            out.append("the energy stage chose another order than the plan's order")
    cover = results.get("cover")
    moved = "relocate" in results
    if cover is not None:
        centres = np.asarray(cover.centres, dtype=float).reshape(-1, 2)
        radius = getattr(cover, "radius", None)
        # NaN is CoverResult's "not given" (a custom method may leave it out)
        if radius is not None and not (np.ndim(radius) == 0 and np.isnan(radius)) \
                and not np.array_equal(radius, inst.radius):
            out.append(f"the cover stage was computed for radius {radius_text(radius)}, the "
                       f"instance's is {radius_text(inst.radius)}")
        if cover.cost != len(centres):
            out.append(f"the cover stage claims {cover.cost!r} locations but holds "
                       f"{len(centres)}")
        if not moved and not _same(centres, locs):
            out.append("the cover stage's centres differ from the plan's locations")
        if not moved and assignment is not None and not _same(cover.assignment, assignment):
            out.append("the cover stage's assignment differs from the plan's assignment")
    tour = results.get("tour")
    if tour is not None and tour.order is not None and not moved:
        pts = np.vstack([np.asarray(inst.start, dtype=float).reshape(1, 2), locs])
        if is_closed_order(tour.order, len(pts)):
            o = np.asarray(tour.order)
            cost = float(inst.travel_pairs(pts[o[:-1]], pts[o[1:]]).sum())
            if abs(cost - tour.cost) > length_tolerance(inst.budget, cost):
                out.append(f"the tour stage claims cost {tour.cost:.9g}, its order is "
                           f"{cost:.9g} long")
            if (energy is None or energy.order is None) and not _same(o, order):
                out.append("the tour stage's order differs from the plan's order")
        else:
            out.append("the tour stage's order is not a closed tour over the plan's points")
    return out


def _zones(inst, route: Route) -> list[str]:
    """No straight segment of the route may enter the interior of a (buffered) no-fly zone;
    touching its boundary is allowed (the buffer is the margin)."""
    if getattr(inst, "zones", None) is None or len(route) < 2:
        return []
    pts = route.points
    seg, zone = inst.zones.entered(pts[:-1], pts[1:])  # shapely, not the planner's test
    if not len(seg):
        return []
    t = int(seg.min())
    z = int(zone[seg == t].min())
    return [f"{len(np.unique(seg))} segment(s) enter a no-fly zone, first: segment {t} "
            f"({_wp(route, t)} -> {_wp(route, t + 1)}) enters zone {z}"]


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.array_equal(a, b)


def _differences(claimed, trusted) -> list[str]:
    """The fields in which a plan's instance differs from the trusted one."""
    out = []
    for name in ("radius", "budget", "reserve", "depot_charges"):
        a, b = getattr(claimed, name, None), getattr(trusted, name, None)
        if not np.array_equal(a, b):
            out.append(f"the plan's instance has {name} = {a!r}, the trusted instance {b!r}")
    for name in ("pois", "stations", "start"):
        a, b = np.asarray(getattr(claimed, name)), np.asarray(getattr(trusted, name))
        if a.shape != b.shape or not np.array_equal(a, b):
            out.append(f"the plan's instance has other {name} than the trusted instance")
    return out


def _order_problems(order, route: Route, m: int) -> list[str]:
    """The plan's order must be one closed tour over 0..m and the order the route serves."""
    order = np.asarray(order)
    if not is_closed_order(order, m + 1):
        return [f"the plan's order is not a closed tour over the start and its {m} locations"]
    served = route.indices[route.mask(Kind.SERVICE)]
    if not np.array_equal(served, order[1:-1] - 1):
        t = int(np.argmax(served != order[1:-1] - 1)) if len(served) == m else 0
        return [f"the route serves the locations in another order than the plan's order "
                f"(first difference at visit {t})"]
    return []


def _wp(route: Route, t: int) -> str:
    w = route[t]
    return f"{w.kind.value} {w.index} ({w.x:.6g}, {w.y:.6g})"


def _idle(inst, route: Route, assignment) -> list[str]:
    """In a per-segment model every waypoint recharges, so a service stop that serves no POI
    would split a long segment for free: every visited service location must lie within
    ``r_i`` of some POI ``i`` (with the coverage tolerance).  Locations the assignment gives a
    POI pass by the assignment's own check; the others are tested against every POI."""
    svc = route.mask(Kind.SERVICE) if len(route) else np.zeros(0, dtype=bool)
    idx, pts = route.indices[svc], route.points[svc]
    if assignment is not None:
        a = np.asarray(assignment)
        if a.shape == (inst.n,) and a.dtype.kind in "iu" and len(a):
            served = np.zeros(max(int(a.max()), int(idx.max(initial=0))) + 1, dtype=bool)
            served[a[a >= 0]] = True
            keep = ~served[np.clip(idx, 0, len(served) - 1)] | (idx < 0)
            idx, pts = idx[keep], pts[keep]
    if not len(pts):
        return []
    from scipy.spatial import cKDTree

    R = inst.radii
    lim = R + coverage_tolerance(R, instance_scale(inst))
    near = cKDTree(inst.pois).query_ball_point(pts, float(lim.max()))
    idle = [t for t, (q, c) in enumerate(zip(pts, near, strict=True))
            if not (np.hypot(*(inst.pois[np.asarray(c, dtype=np.intp)] - q).T)
                    <= lim[np.asarray(c, dtype=np.intp)]).any()]
    if not idle:
        return []
    t = idle[0]
    return [f"{len(idle)} visited service location(s) serve no POI (farther than r from every "
            f"POI), first: location {int(idx[t])} at {tuple(np.round(pts[t], 6).tolist())}; "
            f"the per-segment model recharges at every waypoint, so such a stop would split a "
            f"segment for free"]


def _structure(inst, route: Route, locs: np.ndarray, order) -> list[str]:
    """Structural checks that depend on neither the energy model nor the POIs."""
    out: list[str] = []
    if len(route) < 2:
        out.append(f"the route has {len(route)} waypoint(s); it must leave s and return")
    if not len(route):
        return out
    pts = route.points
    # from the instance, never from the route: a waypoint far away must not widen it
    close = position_tolerance(inst)
    for t in (0, len(route) - 1):
        w = route[t]
        if w.kind is not Kind.START or not (
                np.hypot(w.x - inst.start[0], w.y - inst.start[1]) <= close):
            out.append(f"the route must {'start' if t == 0 else 'end'} at s, "
                       f"but waypoint {t} is {_wp(route, t)}")
    mid = np.flatnonzero(route.mask(Kind.START))
    if len(mid):
        off = np.hypot(*(pts[mid] - inst.start).T)
        if (off > close).any():
            t = int(mid[np.argmax(off)])
            out.append(f"waypoint {t} claims to be the start but is {off.max():.3g} away from s")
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
                   f"{int(missing[0])} {tuple(np.round(locs[missing[0]], 6).tolist())}")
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
    if order is not None:
        out += _order_problems(order, route, len(locs))
    return out


def _coverage(inst, route: Route, locs: np.ndarray, assignment) -> list[str]:
    """Every POI within ``r`` of a visited service waypoint (and of its assigned location),
    with the instance's tolerance."""
    out: list[str] = []
    scale = instance_scale(inst)
    svc = route.mask(Kind.SERVICE) if len(route) else np.zeros(0, dtype=bool)
    visited = route.points[svc]
    if len(visited) == 0:
        out.append(f"no service location is visited, so none of the {inst.n} POIs is served")
    else:
        unserved, dist = uncovered(inst.pois, visited, inst.radius, scale=scale)
        if len(unserved):
            i = int(unserved[0])
            out.append(f"{len(unserved)} POI(s) not within r = {inst.radii[i]:g} of a visited "
                       f"location, first: POI {i} {tuple(np.round(inst.pois[i], 6).tolist())} at "
                       f"{dist[i]:.6g}")
    if assignment is not None and len(locs):
        a = np.asarray(assignment)
        if a.shape != (inst.n,) or a.min() < 0 or a.max() >= len(locs):
            out.append(f"the plan's assignment does not map the {inst.n} POIs to its "
                       f"{len(locs)} locations")
        else:
            far, off = uncovered(inst.pois, locs, inst.radius, scale=scale, assignment=a)
            if len(far):
                i = int(far[np.argmax(off[far])])
                out.append(f"POI {i} is assigned to location {int(a[i])}, {off[i]:.6g} away, "
                           f"more than r = {inst.radii[i]:g}")
    return out
