"""The free-location smallest budget in the battery model without depot charging, case (b):
plans that put three or more POIs on the first and last flights (issue 18, item 2).

The first flight leaves ``s`` full through some disks to a first station, the last comes
from a last station through some disks back to ``s``; the POIs whose middle sortie needs
more than the budget must ride on them, split between the two.  ``min_budget(inst,
"battery", locations="free")`` decides every split (each flight an open close-enough
path, certified); these tests check it against closed forms, a brute force over polar
grids of locations and all orders, and the simulator.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components

import tourplan as tp
from tourplan.deadline import Deadline
from tourplan.energy.budget import sortie_locations
from tourplan.energy.free_budget import FORCED_LIMIT, free_sorties, sortie_point
from tourplan.geometry import distance_matrix
from tourplan.relocation.close_enough import sequence_socp
from tourplan.simulate import simulate_route


def _fly(inst, so, method, B):
    at = inst.replace(budget=B)
    pts = np.vstack([at.start, so.points])
    res = tp.ENERGY_METHODS.call(method, at, pts, so.order)
    order = so.order if res.order is None else res.order
    return simulate_route(at, so.points, order, res.route, res.cost, model="battery",
                          assignment=so.assignment)


def _on_flights(so) -> int:
    """How many POIs the plan puts on its first and last flights (pairs from or to s)."""
    return int(((so.pairs[:, 0] == 0) ^ (so.pairs[:, 1] == 0)).sum())


def straight() -> tp.Instance:
    """Three disks tangent to the segment from s to the only station, too far from it for a
    middle sortie at B = 20, and one disk near the station (one flight needs 2 x 19.2)."""
    return tp.Instance(pois=[[2, 1], [4, -1], [6, 1], [20, 3]], radius=1, budget=10,
                       stations=[[20, 0]], start=[0, 0])


def split() -> tp.Instance:
    """Two disks tangent to the segment from s to each of two stations (above the one, below
    the other): the first flight takes one pair, the last the other, each straight."""
    L = np.sqrt(425)
    u, nu = np.array([20, 5]) / L, np.array([-5, 20]) / L
    v, nv = np.array([20, -5]) / L, np.array([5, 20]) / L
    pois = [3 * u + nu, 6 * u + nu, 3 * v - nv, 6 * v - nv, [20, 0]]
    return tp.Instance(pois=pois, radius=1, budget=10, stations=[[20, 5], [20, -5]],
                       start=[0, 0])


@pytest.mark.parametrize(("make", "want"), [(straight, 20.0), (split, np.sqrt(425))])
@pytest.mark.parametrize("reserve", [0.0, 0.2])
def test_closed_forms(make, want, reserve):
    """Both were MinBudgetUnproven before (three or more POIs on the first and last
    flights); the free value is the closed form and below the fixed locations'."""
    inst = make().replace(reserve=reserve)
    want = want / (1 - reserve)
    b = tp.min_budget(inst, model="battery", locations="free")
    assert b == pytest.approx(want, rel=1e-12)
    so = sortie_locations(inst, "battery")
    assert so.exact and so.budget == b and _on_flights(so) >= 3
    assert b < tp.min_budget(inst, model="battery")
    for method in ("battery", "battery-search"):
        assert _fly(inst, so, method, b * (1 + 1e-9)).feasible
    with pytest.raises(tp.InfeasibleError):  # the plan itself needs B*
        _fly(inst, so, "battery", 0.999 * b)


def test_the_split_uses_both_flights():
    """One pair of disks on the first flight, the other on the last, in the order."""
    so = sortie_locations(split(), "battery")
    first, last = sorted(so.order[1:3] - 1), sorted(so.order[-3:-1] - 1)
    assert sorted([first, last]) == [[0, 1], [2, 3]]
    assert (so.pairs[first, 0] == 0).all() and (so.pairs[last, 1] == 0).all()


def field(seed: int) -> tp.Instance:
    """3-5 POIs, most near s and the others near one or two stations 12-20 away: the first
    and last flights often carry three or more of them."""
    rng = np.random.default_rng(seed)
    n, k = int(rng.integers(3, 6)), int(rng.integers(1, 3))
    ang = rng.uniform(-0.6, 0.6, k)
    S = rng.uniform(12, 20, (k, 1)) * np.c_[np.cos(ang), np.sin(ang)]
    near = int(rng.integers(3, n + 1))
    P = np.vstack([rng.uniform(-4, 8, (near, 2)) * [1, 0.6],
                   S[rng.integers(0, k, n - near)] + rng.uniform(-3, 3, (n - near, 2))])
    return tp.Instance(pois=P, radius=float(rng.uniform(0.5, 1.5)), budget=10.0, stations=S,
                       start=[0.0, 0.0], reserve=float(rng.choice([0.0, 0.1])))


CASE_B = (2, 8, 13, 17, 18, 25, 26, 28)  # seeds of `field` where case (b) wins
OTHER = (0, 6)                           # and two where it does not


# ------------------------------------------------------------------ brute force over grids
def _grid(inst, rings=(0.0, 0.5, 0.8, 0.95, 1.0), angles=48):
    """Polar grids in every disk (``(n, g, 2)``) and their covering radius."""
    t = np.linspace(0, 2 * np.pi, angles, endpoint=False)
    ring = np.c_[np.cos(t), np.sin(t)]
    G = []
    for p, r in zip(inst.pois, inst.radii, strict=True):
        G.append(np.vstack([p] + [p + rho * r * ring for rho in rings if rho > 0]))
    h = float(np.max(inst.radii)) * max(max(np.diff(rings)), np.pi / angles)
    return np.array(G), h


def _grid_flies(inst, G, B) -> bool:
    """Whether some plan over the grid locations (one per POI, any order) flies at B: a DP
    per order over the grid points of consecutive POIs, the label the least energy spent
    since the last charge (less is never worse: a charge fills the battery)."""
    U = (1 - inst.reserve) * B
    s, S = np.asarray(inst.start, float), np.asarray(inst.stations, float)
    ncomp, lab = connected_components(distance_matrix(S) <= U, directed=False)
    comps = [S[lab == c] for c in range(ncomp)]

    def to_comp(X):  # (len(X), ncomp): distance from each point to each component
        return np.stack([distance_matrix(X, C).min(axis=1) for C in comps], axis=1)

    def step(E, A, Bp):
        """Least energy spent on arrival at each point of Bp, from A with E spent."""
        D = distance_matrix(A, Bp)
        direct = np.where(E[:, None] + D <= U, E[:, None] + D, np.inf).min(axis=0)
        reach = (E[:, None] + to_comp(A) <= U).any(axis=0)  # components A can charge in
        out = to_comp(Bp)[:, reach]
        via = np.where(out <= U, out, np.inf).min(axis=1) if reach.any() else np.inf
        return np.minimum(direct, via)

    n = inst.n
    for perm in itertools.permutations(range(n)):
        if perm[0] > perm[-1]:
            continue  # the reverse of a plan is a plan
        E = step(np.zeros(1), s[None], G[perm[0]])
        for a, b in itertools.pairwise(perm):
            if not np.isfinite(E).any():
                break
            E = step(E, G[a], G[b])
        if np.isfinite(step(E, G[perm[-1]], s[None])).any():
            return True
    return False


@pytest.mark.parametrize("seed", CASE_B + OTHER)
def test_against_a_grid_brute_force(seed):
    """No plan over fine polar grids (any order, any charging) flies below B*, and one
    flies just above it; the proof's plan flies at B* (1 + 1e-9), not at 0.999 B*, and B*
    is never above the fixed locations' value."""
    inst = field(seed)
    so = free_sorties(inst, "battery")
    assert so.exact and (_on_flights(so) >= 3) == (seed in CASE_B)
    b = so.budget
    G, h = _grid(inst)
    assert not _grid_flies(inst, G, b * (1 - 1e-9))
    # within the grid's resolution (2 h per POI on a flight); measured: within 1e-4 B*
    assert _grid_flies(inst, G, min(b * (1 + 1e-3), b + 2 * inst.n * h / (1 - inst.reserve)))
    assert _fly(inst, so, "battery", b * (1 + 1e-9)).feasible
    with pytest.raises(tp.InfeasibleError):
        _fly(inst, so, "battery", 0.999 * b)
    assert b <= tp.min_budget(inst, model="battery") * (1 + 1e-12)


def _condition(inst, B) -> bool:
    """The proof's necessary condition at B, by brute force over disk orders with certified
    lower bounds (the SOCP of each order): one closed flight through every disk, or a
    component K of the stations' graph (edges <= U) in which the POIs without a middle
    sortie (x -> q -> y <= U, x and y in K) split between a first and a last flight, each an
    open path from s through its disks in some order to a station of K, <= U."""
    U = (1 - inst.reserve) * B
    P, R, s, S = inst.pois, inst.radii, np.asarray(inst.start, float), inst.stations
    n = inst.n
    ds = np.maximum(np.hypot(*(P - s).T) - R, 0)
    if 2 * ds.max() <= U and any(sequence_socp(P, R, s, perm)[0] <= U
                                 for perm in itertools.permutations(range(n))
                                 if perm[0] <= perm[-1]):
        return True
    ncomp, lab = connected_components(distance_matrix(S) <= U, directed=False)
    for c in range(ncomp):
        K = S[lab == c]
        if np.hypot(*(K - s).T).min() > U:
            continue
        mid = [any(sortie_point(x, y, P[p], R[p])[0] <= U for x in K for y in K)
               for p in range(n)]
        F = [p for p in range(n) if not mid[p]]

        def flight(A, K=K):
            return any(sequence_socp(P, R, s, perm, end=z)[0] <= U
                       for z in K for perm in itertools.permutations(A)) if A else True

        for size in range(len(F) + 1):
            for A in itertools.combinations(F, size):
                if flight(list(A)) and flight([p for p in F if p not in A]):
                    return True
    return False


@pytest.mark.parametrize("seed", CASE_B[:4])
def test_the_condition_fails_below_the_budget(seed):
    inst = field(seed)
    b = tp.min_budget(inst, model="battery", locations="free")
    assert not _condition(inst, 0.999 * b)


def test_the_default_pipeline_flies_case_b():
    """The default pipeline's fallback (plan._fly_anyway, relocation "sorties") flies the
    proof's plan at B* (1 + 1e-9) where its cover cannot."""
    for inst in (straight(), split()):
        b = tp.min_budget(inst, model="battery", locations="free")
        plan = tp.plan(inst.replace(budget=b * (1 + 1e-9)), cover="fastcover+",
                       tour="local-search", relocate=False, time_limit=20)
        sim = tp.simulate(plan)
        assert sim.feasible and sim.model == "battery", sim.problems
        assert plan.relocate is not None and plan.relocate.method == "sorties"


def test_beyond_the_limit_it_stays_unproven(monkeypatch):
    """Eleven disks tangent to the segment from s to the station: eleven POIs forced onto
    the flights, more than FORCED_LIMIT, so only bounded (lower <= 20 <= upper, and the plan
    at upper flies); with the limit raised, exact."""
    from tourplan.energy import free_budget

    assert FORCED_LIMIT == 10
    pois = [[1 + 0.75 * i, (-1) ** i] for i in range(11)] + [[20, 3]]  # x < 9: forced
    inst = tp.Instance(pois=pois, radius=1, budget=10, stations=[[20, 0]], start=[0, 0])
    with pytest.raises(tp.MinBudgetUnproven) as err:
        tp.min_budget(inst, model="battery", locations="free")
    assert err.value.lower <= 20 <= err.value.upper
    so = sortie_locations(inst, "battery")
    assert not so.exact and "more than 10" in so.reason
    assert _fly(inst, so, "battery", so.budget * (1 + 1e-9)).feasible
    monkeypatch.setattr(free_budget, "FORCED_LIMIT", 11)
    assert tp.min_budget(inst, model="battery", locations="free") == pytest.approx(20, 1e-12)


def test_a_deadline_stops_it_with_bounds():
    """Stopped by the deadline (counted in checks, not seconds) before or inside the flights'
    search: unproven, reason "time limit", with bounds around the exact value."""
    inst = split()
    exact = tp.min_budget(inst, model="battery", locations="free")
    inside = done = 0
    for k in range(10):
        try:
            got = tp.min_budget(inst, model="battery", locations="free",
                                time_limit=Deadline.after_checks(k))
        except tp.MinBudgetUnproven as exc:
            assert exc.reason == "time limit" and "time limit passed" in str(exc)
            assert exc.lower <= exact * (1 + 1e-12) <= exc.upper * (1 + 2e-12)
            inside += np.isfinite(exc.upper)  # a plan found before the stop: inside
        else:
            assert got == exact
            done += 1
    assert inside and done
