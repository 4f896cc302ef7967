import numpy as np
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.figure import Figure

import tourplan as tp
from tourplan import plot


def test_plot_plan_draws_legs_through_stations_differently(tmp_path, paper_plan):
    p = paper_plan
    assert p.n_charges > 0
    ax = plot.plot_plan(p)
    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    labels = {c.get_label() for c in lines}
    assert labels == {"direct leg", "leg via stations"}
    direct = next(c for c in lines if c.get_label() == "direct leg")
    charged = next(c for c in lines if c.get_label() == "leg via stations")
    assert not np.allclose(direct.get_colors(), charged.get_colors())
    # every route segment is drawn exactly once
    assert len(direct.get_segments()) + len(charged.get_segments()) == len(p.route) - 1
    disks = [c for c in ax.collections if isinstance(c, PatchCollection)]
    assert len(disks) == 1 and len(disks[0].get_paths()) == len(p.locations)
    out = plot.save(ax, tmp_path / "plan.png")
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_plot_instance_on_given_axes():
    inst = tp.Instance.paper(n=40, seed=1)
    ax = Figure().subplots()
    assert plot.plot_instance(inst, tp.cover(inst.pois, inst.radius), ax=ax) is ax
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "POI (40)" in labels and "station (175)" in labels and "start s" in labels


def test_battery_and_relocated_plans_plot(tmp_path):
    from tourplan import plot

    inst = tp.Instance.paper(n=40, budget_pct=25, stations_pct=7, seed=0)
    p = tp.plan(inst, tour="local-search", energy="battery-search", preset="paper")
    ax = plot.plot_plan(p)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "flights between charges" in labels and len(labels) == len(set(labels))
    q = tp.plan(tp.Instance.paper(n=40, seed=1), tour="local-search", relocate=True, preset="paper")
    ax = plot.plot_plan(q, regions=True)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "coverage region" in labels and len(labels) == len(set(labels))
    assert plot.save(ax, tmp_path / "r.png").stat().st_size > 10_000
