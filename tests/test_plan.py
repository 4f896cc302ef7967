import numpy as np
import pytest

import tourplan as tp
from tourplan.route import Kind


@pytest.fixture(scope="module")
def plan(paper_plan):
    return paper_plan


def test_plan_is_the_paper_pipeline(plan):
    assert plan.cover.method == "fastcover+" and plan.tour.method == "christofides"
    assert plan.energy.method == "leg" and plan.energy_model == "leg"
    assert np.array_equal(plan.locations, plan.cover.centres)
    assert plan.order[0] == 0 and plan.order[-1] == 0
    assert sorted(plan.order[:-1].tolist()) == list(range(len(plan.locations) + 1))
    assert set(plan.runtimes) == {"cover", "tour", "energy", "total"}
    assert plan.runtimes["total"] >= plan.runtimes["cover"] + plan.runtimes["tour"]
    # the route visits the tour locations in the tour's order
    kinds = plan.route.kinds()
    tour_idx = [0 if k is Kind.START else i + 1
                for k, i in zip(kinds, plan.route.indices.tolist(), strict=True)
                if k is not Kind.STATION]
    assert tour_idx == plan.order.tolist()
    assert plan.length == pytest.approx(plan.route.length)
    assert plan.length >= plan.tour.cost - 1e-9


def test_plan_json_round_trip(plan, tmp_path):
    back = tp.Plan.from_json(plan.to_json())
    assert back.instance == plan.instance and back.length == plan.length
    assert np.array_equal(back.order, plan.order) and np.array_equal(back.locations, plan.locations)
    assert np.array_equal(back.route.points, plan.route.points)
    assert back.route.kinds() == plan.route.kinds()
    assert np.array_equal(back.cover.assignment, plan.cover.assignment)
    assert back.tour.cost == plan.tour.cost and back.tour.status is plan.tour.status
    assert tp.simulate(back).feasible
    loaded = tp.load(tp.save(plan, tmp_path / "plan.json"))
    assert isinstance(loaded, tp.Plan) and loaded.length == plan.length


def test_plan_from_bad_json():
    with pytest.raises(tp.FormatError, match="invalid JSON"):
        tp.Plan.from_json("{")
    with pytest.raises(tp.FormatError, match="'format' is 'tourplan.instance', expected"):
        tp.Plan.from_json('{"format": "tourplan.instance"}')
    with pytest.raises(tp.FormatError, match="missing field"):
        tp.Plan.from_json('{"format": "tourplan.plan", "version": 1}')


@pytest.mark.parametrize("stage", ["cover", "tour", "energy"])
def test_unknown_methods_fail_before_any_work(stage):
    with pytest.raises(ValueError, match=f"unknown {stage} method 'bogus'"):
        tp.plan(tp.Instance.paper(n=5), **{stage: "bogus"}, preset="paper")


def test_other_cover_and_tour_methods(plan):
    inst = plan.instance
    alt = tp.plan(inst, cover="fastcover", tour="greedy", energy="leg-astar", preset="paper")
    assert tp.simulate(alt).feasible
    assert len(alt.locations) >= len(plan.locations)
