"""Tests of the exact energy-constrained TSP (formulations.energy_tsp), both energy models."""

import dataclasses
import itertools
from types import SimpleNamespace

import numpy as np
import pytest

import tourplan as tp
from formulations import energy_tsp
from tourplan.energy.leg import _astar, leg_matrix

SIDE = 10.0


def tiny(seed, m=5, k=4, budget=0.45, reachable=True, **kw):
    """Stations uniform in a square, then locations (the POIs too).

    With ``reachable`` every location lies within ``0.45 Q`` of a station or
    ``s``, so that it can be served in the battery model on its own (the
    instance may still be infeasible as a whole).
    """
    rng = np.random.default_rng(seed)
    st = rng.uniform(0, SIDE, (k, 2))
    start = np.array([SIDE / 2, SIDE / 2])
    charge = np.vstack([st, start])
    Q = budget * SIDE * (1 - kw.get("reserve", 0.0))
    locs = []
    while len(locs) < m:
        x = rng.uniform(0, SIDE, 2)
        if not reachable or np.hypot(*(charge - x).T).min() <= 0.45 * Q:
            locs.append(x)
    locs = np.array(locs)
    inst = tp.Instance(pois=locs, radius=0.01 * SIDE, budget=budget * SIDE, stations=st,
                       start=start, **kw)
    return inst, locs


# ---------------------------------------------------------------------------
# brute force references, independent of the solver's arcs, matrices and MILP


def brute_leg(inst, locs):
    """Shortest leg-model route over all orders; legs by the paper's A* (plain Python)."""
    pts = np.vstack([inst.start, locs])
    p = len(pts)
    L = np.full((p, p), np.inf)
    for u in range(p):
        for v in range(p):
            if u != v:
                got = _astar(np.vstack([pts[u], pts[v], inst.stations]), inst.budget)
                if got is not None:
                    L[u, v] = got[0]
    best = np.inf
    for perm in itertools.permutations(range(1, p)):
        o = (0, *perm, 0)
        best = min(best, sum(L[a, b] for a, b in zip(o[:-1], o[1:])))
    return best


def brute_battery(inst, locs):
    """Shortest battery route over all orders and all simple charging sequences per leg.

    For each order, a pass along the legs keeps every (energy spent, length)
    label that no other label beats in both (less spent and shorter is never
    worse); each leg is flown direct or through any sequence of distinct
    charging points with every hop within the usable budget.
    """
    Q = inst.usable_budget * (1 + 1e-12)
    pts = np.vstack([inst.start, locs])
    p = len(pts)
    cps = [tuple(c) for c in inst.stations] + ([tuple(inst.start)] if inst.depot_charges else [])
    seqs = [seq for j in range(1, len(cps) + 1) for seq in itertools.permutations(range(len(cps)), j)]
    d = lambda a, b: float(np.hypot(a[0] - b[0], a[1] - b[1]))  # noqa: E731
    options = {}
    for u in range(p):
        for v in range(p):
            if u == v:
                continue
            opts = []
            if d(pts[u], pts[v]) <= Q:
                opts.append(("direct", d(pts[u], pts[v])))
            for seq in seqs:
                hops = [d(cps[a], cps[b]) for a, b in zip(seq[:-1], seq[1:])]
                if all(h <= Q for h in hops):
                    dep, arr = d(pts[u], cps[seq[0]]), d(cps[seq[-1]], pts[v])
                    if arr <= Q:
                        opts.append(("station", dep, dep + sum(hops) + arr, arr))
            options[u, v] = opts
    best = np.inf
    for perm in itertools.permutations(range(1, p)):
        o = (0, *perm, 0)
        labels = [(0.0, 0.0)]
        for u, v in zip(o[:-1], o[1:]):
            new = []
            for e, length in labels:
                for opt in options[u, v]:
                    if opt[0] == "direct":
                        if e + opt[1] <= Q:
                            new.append((e + opt[1], length + opt[1]))
                    elif e + opt[1] <= Q:
                        new.append((opt[3], length + opt[2]))
            labels = [a for a in new if not any(b[0] <= a[0] and b[1] < a[1] for b in new)]
            if not labels:
                break
        if labels:
            best = min(best, min(length for _, length in labels))
    return best


def as_plan(inst, locs, res):
    return SimpleNamespace(instance=inst, locations=locs, route=res.route, length=res.cost,
                           energy_model=res.model)


def check_plan(inst, locs, res):
    """``tp.simulate`` in the result's model, with the usable budget as B.

    Mid-route stops at ``s`` (``depot_charges``) are replayed as a station
    placed at ``s``, which is what they are; the battery replay runs with
    ``B = usable_budget`` so that the reserve is checked too.
    """
    route = res.route
    trusted = inst.replace(budget=inst.usable_budget, reserve=0.0) if res.model == "battery" else inst
    kinds = route.kinds()
    mid = [t for t in range(1, len(route) - 1) if kinds[t] is tp.route.Kind.START]
    if mid:
        assert inst.depot_charges, "the route stops at s mid-tour without depot_charges"
        k = inst.k
        trusted = trusted.replace(stations=np.vstack([inst.stations, inst.start]))
        wps = [tuple(w) for w in route]
        for t in mid:
            wps[t] = (tp.route.Kind.STATION, k, *wps[t][2:])
        route = tp.route.Route.from_waypoints(wps)
    sim = tp.simulate(SimpleNamespace(instance=trusted, locations=locs, route=route,
                                      length=res.cost, energy_model=res.model), res.model)
    assert sim.feasible, sim.problems
    return sim
