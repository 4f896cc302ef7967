"""The smallest budget over all plans (``min_budget(locations="free")``) and its sorties."""

import dataclasses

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


def _fly(inst, so, model, method):
    B = so.budget * (1 + 1e-9)
    at = inst.replace(budget=B)
    pts = np.vstack([at.start, so.points])
    res = tp.ENERGY_METHODS.call(method, at, pts, so.order)
    order = so.order if res.order is None else res.order
    return simulate_route(at, so.points, order, res.route, res.cost, model=model,
                          assignment=np.arange(inst.n))


@pytest.mark.parametrize("seed", range(20))
def test_sorties_fly_at_the_budget(seed):
    """battery-search and the leg router fly the sortie locations at B* (1 + 1e-9)."""
    inst = random_instance(seed)
    for model, method in (("battery", "battery-search"), ("leg", "leg")):
        so = sortie_locations(inst, model)
        assert np.all(np.hypot(*(so.points - inst.pois).T) <= inst.radius * (1 + 1e-12))
        sim = _fly(inst, so, model, method)
        assert sim.feasible, (model, sim)
        if model == "battery":  # exact in the battery model on these instances
            assert so.exact
            assert so.budget == tp.min_budget(inst, model=model, locations="free")


def _battery_condition(inst, B) -> bool:
    """The proof's necessary condition at B, re-derived by brute force over charge points."""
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


def test_leg_condition_fails_below_the_budget():
    """Where the leg value is exact (its lower bound meets the sorties), 0.999 B* leaves a
    disk that no segment <= B joins to s (the bottleneck condition)."""
    inst = tp.Instance(pois=[[5, 4], [5, -4]], radius=1, budget=10, start=[0, 0],
                       stations=[[5, 0]])
    so = sortie_locations(inst, "leg")
    assert so.exact and so.budget == pytest.approx(5, 1e-12) and so.lower == so.budget
    assert tp.min_budget(inst, model="leg", locations="free") == so.budget
    assert _fly(inst, so, "leg", "leg").feasible
    with pytest.raises(tp.InfeasibleError):  # s -> station is 5 > 0.999 B*
        _fly(inst, dataclasses.replace(so, budget=0.999 * so.budget), "leg", "leg")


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
