"""The smallest budget over all plans (``min_budget(locations="free")``) and its sorties."""


import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components

import tourplan as tp
from tourplan.energy.budget import round_up, sortie_locations
from tourplan.energy.free_budget import sortie_point
from tourplan.geometry import distance_matrix
from tourplan.simulate import simulate_route

MODELS = ("battery", "leg")


def random_instance(seed: int) -> tp.Instance:
    rng = np.random.default_rng(seed)
    n, k = int(rng.integers(4, 16)), int(rng.integers(1, 6))
    return tp.Instance(pois=rng.uniform(0, 30, (n, 2)), radius=float(rng.uniform(0.5, 3)),
                       budget=10.0, stations=rng.uniform(0, 30, (k, 2)),
                       start=rng.uniform(0, 30, 2), reserve=float(rng.choice([0, 0.1, 0.2])),
                       depot_charges=bool(rng.integers(2)))


def test_one_poi_closed_form():
    inst = tp.Instance(pois=[[3, 3]], radius=1, budget=7)
    want = 2 * (np.sqrt(18) - 1)
    assert tp.min_budget(inst, model="battery", locations="free") == pytest.approx(want, 1e-13)
    # the leg model: each segment s -> q and q -> s on its own
    assert tp.min_budget(inst, model="leg", locations="free") == pytest.approx(want / 2, 1e-13)
    # with a 20 % reserve the usable budget is 0.8 B
    res = inst.replace(reserve=0.2)
    assert tp.min_budget(res, model="battery", locations="free") == pytest.approx(want / 0.8,
                                                                                 1e-13)


def test_sortie_point_against_a_dense_circle():
    rng = np.random.default_rng(5)
    for _ in range(300):
        x, y, c = rng.uniform(-5, 5, (3, 2))
        r = float(rng.uniform(0.05, 3))
        g, q = sortie_point(x, y, c, r)
        assert np.hypot(*(q - c)) <= r * (1 + 1e-12)
        assert g == pytest.approx(np.hypot(*(q - x)) + np.hypot(*(q - y)), rel=1e-14)
        t = np.linspace(0, 2 * np.pi, 20001)
        Q = np.vstack([c + r * np.c_[np.cos(t), np.sin(t)], [c]])
        brute = (np.hypot(*(Q - x).T) + np.hypot(*(Q - y).T)).min()
        d = y - x
        u = np.clip(np.dot(c - x, d) / np.dot(d, d), 0, 1)
        if np.hypot(*(x + u * d - c)) <= r:
            brute = np.hypot(*d)
        assert g <= brute * (1 + 1e-14)
        assert g >= brute - 1e-6 * brute  # the grid of 20001 angles is within ~1e-7 of it


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("model", MODELS)
def test_never_above_the_fixed_locations(seed, model):
    inst = random_instance(seed)
    try:
        fixed = tp.min_budget(inst, model=model)
    except tp.MinBudgetUnproven as exc:
        fixed = exc.upper
    try:
        free = tp.min_budget(inst, model=model, locations="free")
    except tp.MinBudgetUnproven as exc:
        free = exc.upper
        assert exc.lower <= free
    assert free <= fixed * (1 + 1e-12)


def test_locations_option_is_checked():
    inst = tp.Instance(pois=[[3, 3]], radius=1, budget=7)
    assert tp.min_budget(inst, locations="fixed") == tp.min_budget(inst)
    with pytest.raises(ValueError, match="locations"):
        tp.min_budget(inst, locations="anywhere")


def _fly(inst, so, model, method, B=None):
    B = so.budget * (1 + 1e-9) if B is None else B
    at = inst.replace(budget=B)
    pts = np.vstack([at.start, so.points])
    res = tp.ENERGY_METHODS.call(method, at, pts, so.order)
    order = so.order if res.order is None else res.order
    return simulate_route(at, so.points, order, res.route, res.cost, model=model,
                          assignment=so.assignment)


@pytest.mark.parametrize("seed", range(20))
def test_sorties_fly_at_the_budget(seed):
    """battery-search and the leg router fly the proof's locations at B* (1 + 1e-9)."""
    inst = random_instance(seed)
    for model, method in (("battery", "battery-search"), ("leg", "leg")):
        so = sortie_locations(inst, model)
        served = so.points[so.assignment]
        assert np.all(np.hypot(*(served - inst.pois).T) <= inst.radius * (1 + 1e-12))
        sim = _fly(inst, so, model, method)
        assert sim.feasible, (model, sim)
        assert so.exact
        if model == "battery":  # exact in the battery model on these instances
            assert so.budget == tp.min_budget(inst, model=model, locations="free")


def _battery_condition(inst, B) -> bool:
    """The proof's necessary condition at B, re-derived by brute force over charge points
    (without depot charging, at most two POIs on the first and last flights, one on each:
    enough for these instances; tests/test_free_budget_battery.py checks every split)."""
    U = (1 - inst.reserve) * B
    P, r, s, S = inst.pois, inst.radius, inst.start, inst.stations
    g = lambda x, y, p: sortie_point(x, y, p, r)[0]  # noqa: E731
    if inst.depot_charges:
        N = np.vstack([S, s[None]])
        _, lab = connected_components(distance_matrix(N) <= U, directed=False)
        N = N[lab == lab[-1]]  # the charge nodes s reaches
        return all(any(g(x, y, p) <= U for x in N for y in N) for p in P)
    if inst.n == 1 and 2 * max(0, np.hypot(*(P[0] - s)) - r) <= U:
        return True
    ncomp, lab = connected_components(distance_matrix(S) <= U, directed=False)
    for c in range(ncomp):
        K = S[lab == c]
        if np.hypot(*(K - s).T).min() > U:
            continue
        off = [p for p in P if not any(g(x, y, p) <= U for x in K for y in K)]
        if all(any(g(s, z, p) <= U for z in K) for p in off) and len(off) <= 2:
            return True
    return False


@pytest.mark.parametrize("seed", range(20))
def test_condition_fails_below_the_budget(seed):
    inst = random_instance(seed)
    B = tp.min_budget(inst, model="battery", locations="free")
    assert _battery_condition(inst, B * (1 + 1e-9))
    assert not _battery_condition(inst, B * 0.999)


def test_leg_closed_forms():
    """The leg model relays through stations and through chains of locations, never
    through s (the route leaves it once and reaches it once)."""
    one = tp.Instance(pois=[[3, 3]], radius=1, budget=7)
    assert tp.min_budget(one, model="leg", locations="free") == pytest.approx(np.sqrt(18) - 1,
                                                                              1e-13)
    # two disks on either side of s: each is 2 from s, but 4 from each other
    two = tp.Instance(pois=[[3, 0], [-3, 0]], radius=1, budget=7)
    assert tp.min_budget(two, model="leg", locations="free") == pytest.approx(4, 1e-13)
    # a station beside s relays between them
    relay = two.replace(stations=[[0, 0.5]])
    want = np.hypot(3, 0.5) - 1
    assert tp.min_budget(relay, model="leg", locations="free") == pytest.approx(want, 1e-13)
    # per-POI radii: the disk-disk gap is |pq| - r_p - r_q
    radii = tp.Instance(pois=[[2, 0], [10, 0]], radius=[1.5, 2.5], budget=7)
    assert tp.min_budget(radii, model="leg", locations="free") == pytest.approx(4, 1e-13)
    for inst in (one, two, relay, radii):
        assert _fly(inst, sortie_locations(inst, "leg"), "leg", "leg").feasible


def _least(a, ra, b, rb):
    """The least distance between a point of disk (a, ra) and one of disk (b, rb)."""
    return max(0.0, float(np.hypot(*(np.asarray(a) - b))) - ra - rb)


def _leg_condition(inst, B) -> bool:
    """The proof's necessary condition at B: the stations and disks joined by least
    distances <= B have one component holding every disk and a node within B of s."""
    S, P, R, s = inst.stations, inst.pois, inst.radii, inst.start
    nodes = [(c, 0.0) for c in S] + list(zip(P, R, strict=True))
    W = np.array([[_least(a, ra, b, rb) for b, rb in nodes] for a, ra in nodes])
    _, lab = connected_components(W <= B, directed=False)
    near = np.array([_least(s, 0.0, a, ra) <= B for a, ra in nodes])
    disks = lab[inst.k:]
    return bool((disks == disks[0]).all() and near[lab == disks[0]].any())


def _grid_budget(inst, rings=6, angles=24):
    """The least B at which some plan over a polar grid of locations in each disk exists
    (copies allowed: the closed walk over a spanning tree), by bisection over distances;
    and the grid's covering radius."""
    S, P, R, s = inst.stations, inst.pois, inst.radii, inst.start
    t = np.linspace(0, 2 * np.pi, angles, endpoint=False)
    ring = np.c_[np.cos(t), np.sin(t)]
    cand = np.vstack([p + (rho[:, None, None] * ring[None]).reshape(-1, 2)
                      for p, r in zip(P, R, strict=True) for rho in [np.linspace(0, r, rings)]])
    X = np.vstack([S, cand])
    covers = distance_matrix(X, P) <= R * (1 + 1e-12)
    covers[:inst.k] = False          # a station is no service location
    D = distance_matrix(X)
    ds = np.hypot(*(X - s).T)

    def ok(B):
        _, lab = connected_components(D <= B, directed=False)
        return any(covers[lab == c].any(axis=0).all() for c in np.unique(lab[ds <= B]))

    vals = np.unique(np.r_[D[np.triu_indices(len(X), 1)], ds])
    lo, hi = 0, len(vals) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if ok(vals[mid]) else (mid + 1, hi)
    return float(vals[lo]), float(np.max(R)) * max(1 / (rings - 1), np.pi / angles)


@pytest.mark.parametrize("seed", range(12))
def test_leg_budget_equals_a_grid_brute_force(seed):
    """B* <= the grid's least budget <= B* + 2 h (h: the grid's covering radius): a grid
    plan is a plan, and the disks' points are within h of the grid's."""
    rng = np.random.default_rng(1000 + seed)
    n, k = int(rng.integers(2, 4)), int(rng.integers(0, 2))
    inst = tp.Instance(pois=rng.uniform(0, 10, (n, 2)), radius=float(rng.uniform(0.5, 2)),
                       budget=10.0, stations=rng.uniform(0, 10, (k, 2)).reshape(-1, 2),
                       start=rng.uniform(0, 10, 2))
    b = tp.min_budget(inst, model="leg", locations="free")
    grid, h = _grid_budget(inst)
    assert b <= grid * (1 + 1e-12)
    assert grid <= b + 2 * h
    assert _leg_condition(inst, b * (1 + 1e-9)) and not _leg_condition(inst, 0.999 * b)


@pytest.mark.parametrize("seed", range(20))
def test_leg_chain_plan_flies_at_b_star(seed):
    """The chain plan flies at B* (1 + 1e-9) (and, built for it, at 1.5 B*); the proof's
    necessary condition holds there and fails at 0.999 B*."""
    inst = random_instance(seed)
    if seed % 2:
        inst = inst.replace(radius=np.random.default_rng(seed).uniform(0.5, 3, inst.n))
    so = sortie_locations(inst, "leg")
    b = tp.min_budget(inst, model="leg", locations="free")
    assert so.exact and so.budget == b and so.lower == b
    served = so.points[so.assignment]
    assert np.all(np.hypot(*(served - inst.pois).T) <= inst.radii * (1 + 1e-12))
    assert _fly(inst, so, "leg", "leg").feasible
    wide = sortie_locations(inst, "leg", budget=1.5 * b)
    assert len(wide.points) <= len(so.points)
    assert _fly(inst, wide, "leg", "leg", B=1.5 * b).feasible
    assert _leg_condition(inst, b * (1 + 1e-9))
    assert not _leg_condition(inst, 0.999 * b)
    with pytest.raises(tp.InfeasibleError):  # the chain itself needs B*
        _fly(inst, so, "leg", "leg", B=0.999 * b)


def test_round_up_is_plannable():
    for x in (23.69592123, 2.0, 1e-7 * np.pi, 12345678.9):
        y = round_up(x)
        assert y >= x and float(f"{y:.6g}") == y
        assert y - x <= 1e-5 * abs(x)


def test_printed_budgets_are_plannable():
    """diagnose's figures are rounded up: a value printed is never below B*."""
    from tourplan.energy.budget import budgets

    for seed in range(4):
        inst = random_instance(seed)
        for model in MODELS:
            b = budgets(inst, model=model)
            for key in ("fixed", "free"):
                if b[key]["proven"]:
                    assert float(b[key]["text"]) >= b[key]["value"]


@pytest.mark.parametrize("seed", range(6))
def test_battery_one_flight_equals_the_cetsp_brute_force(seed):
    """Without depot charging and without a station in reach, one flight through every
    disk is the only plan: B* is the close-enough TSP optimum over 1 - reserve (the
    certified search), which the brute force over all disk orders confirms."""
    from formulations.cetsp_bnb import brute_force

    rng = np.random.default_rng(2000 + seed)
    n = int(rng.integers(2, 6))
    far = [] if seed % 2 else [[500.0, 500.0]]  # a station no flight can use
    inst = tp.Instance(pois=rng.uniform(0, 20, (n, 2)), radius=float(rng.uniform(0.5, 2)),
                       budget=10.0, stations=np.reshape(far, (-1, 2)),
                       start=rng.uniform(0, 20, 2), reserve=float(rng.choice([0, 0.1])))
    keep = 1 - inst.reserve
    want = brute_force(inst.pois, inst.radius, inst.start) / keep
    b = tp.min_budget(inst, model="battery", locations="free")
    assert b == pytest.approx(want, rel=2e-6)
    assert b <= tp.min_budget(inst, model="battery") * (1 + 1e-12)  # never above fixed
    so = sortie_locations(inst, "battery")
    assert so.exact and so.budget == b
    assert _fly(inst, so, "battery", "battery-search").feasible
    # the necessary condition (a closed tour through every disk of length <= U) fails
    assert want * keep > 0.999 * b * keep


@pytest.mark.parametrize("seed", range(8))
def test_battery_per_poi_radii(seed):
    """Per-POI radii (each POI's own disk) in the battery model: the sorties fly at B* and
    B* is never above the fixed locations' (the compiled sorties took one radius only)."""
    inst = random_instance(seed)
    inst = inst.replace(radius=np.random.default_rng(seed).uniform(0.5, 3, inst.n))
    so = sortie_locations(inst, "battery")
    served = so.points[so.assignment]
    assert np.all(np.hypot(*(served - inst.pois).T) <= inst.radii * (1 + 1e-12))
    assert _fly(inst, so, "battery", "battery-search").feasible
    assert so.budget <= tp.min_budget(inst, model="battery") * (1 + 1e-12)
