"""The default preset flies at every budget B >= B* (issue 18 item 2).

B* is the smallest budget over all plans (``min_budget(..., locations="free")``); the
default pipeline falls back to the per-POI sorties of that proof (relocation method
``"sorties"``) where its own locations cannot fly.  Each instance is planned at
B* (1 + 1e-9) and the plan must pass the independent simulator in the battery model.
"""

from __future__ import annotations

import numpy as np
import pytest

import tourplan as tp
from tourplan.energy.budget import min_budget
from tourplan.energy.free_budget import MinBudgetUnproven


def field(seed: int) -> tp.Instance:
    rng = np.random.default_rng(seed)
    n, k = int(rng.integers(4, 12)), int(rng.integers(2, 6))
    return tp.Instance(pois=rng.uniform(0, 16, (n, 2)), radius=float(rng.uniform(0.5, 1.5)),
                       budget=10.0, stations=rng.uniform(0, 16, (k, 2)),
                       reserve=float(rng.choice([0.0, 0.1])),
                       depot_charges=bool(rng.integers(2)), name=f"field {seed}")


def test_the_default_flies_at_b_star_on_20_instances():
    flown, fell_back = 0, 0
    for seed in range(40):
        inst = field(seed)
        try:
            b_star = min_budget(inst, "free", model="battery")
        except MinBudgetUnproven:
            continue
        # no time limit: each plan takes under a second here, and a wall-clock limit let a
        # loaded machine stop the fallback's B* search before it found the plan
        plan = tp.plan(inst.replace(budget=b_star * (1 + 1e-9)))
        sim = tp.simulate(plan)
        assert sim.feasible and sim.model == "battery", (seed, sim.problems)
        flown += 1
        fell_back += plan.relocate is not None and plan.relocate.method == "sorties"
        if flown == 20:
            break
    assert flown == 20
    assert fell_back > 0  # the fallback was needed at B* (else this test shows nothing)


def test_below_b_star_the_default_says_so():
    inst = field(3)
    b_star = min_budget(inst, "free", model="battery")
    with pytest.raises(tp.InfeasibleError, match="preset='paper'") as err:
        tp.plan(inst.replace(budget=b_star * 0.999), time_limit=10)
    assert "smallest budget over all plans" in str(err.value)


def small_field(seed: int) -> tp.Instance:
    rng = np.random.default_rng(seed)
    n, k = int(rng.integers(3, 9)), int(rng.integers(0, 4))
    return tp.Instance(pois=rng.uniform(0, 16, (n, 2)), radius=float(rng.uniform(0.5, 1.5)),
                       budget=10.0, stations=rng.uniform(0, 16, (k, 2)).reshape(-1, 2),
                       name=f"small field {seed}")


def test_the_default_flies_at_the_leg_b_star_on_20_instances():
    """The leg model's B* is exact (no MinBudgetUnproven) and the default pipeline in that
    model flies at B* (1 + 1e-9): where its cover cannot, the proof's chain plan does."""
    fell_back = 0
    for seed in range(20):
        inst = small_field(seed)
        b_star = min_budget(inst, "free", model="leg")
        plan = tp.plan(inst.replace(budget=b_star * (1 + 1e-9)), model="leg", time_limit=0.5)
        sim = tp.simulate(plan)
        assert sim.feasible and sim.model == "leg", (seed, sim.problems)
        fell_back += plan.relocate is not None and plan.relocate.method == "sorties"
    assert fell_back > 0
    # below B* no plan exists at all, and the error gives B*
    with pytest.raises(tp.InfeasibleError, match="smallest budget over all plans"):
        tp.plan(inst.replace(budget=b_star * 0.999), model="leg", time_limit=0.5)


def test_the_default_flies_one_flight_at_b_star():
    """No stations, no depot charging: the only plan is one flight through every disk;
    B* is the close-enough TSP optimum (certified) and the default flies there."""
    for seed in range(5):
        rng = np.random.default_rng(300 + seed)
        inst = tp.Instance(pois=rng.uniform(0, 16, (int(rng.integers(2, 7)), 2)), radius=1.0,
                           budget=10.0, reserve=float(rng.choice([0.0, 0.1])))
        b_star = min_budget(inst, "free", model="battery")
        assert np.isfinite(b_star)
        plan = tp.plan(inst.replace(budget=b_star * (1 + 1e-9)), time_limit=1)
        sim = tp.simulate(plan)
        assert sim.feasible and sim.model == "battery", (seed, sim.problems)
