"""The time model: battery-search for duration against battery-search for length.

For each paper instance (``fastcover+`` cover, local-search order) and each
time model (charging at a rate, battery swaps, both), ``energy="battery-search"``
with ``objective="length"`` and ``objective="duration"``: seconds taken, the
mission's duration (flight + service + charging) and the number of charging
stops.  The duration search is never slower in mission time (it keeps the
length search's order when it finds nothing faster).

Usage::

    PYTHONPATH=. python benchmarks/time_model.py            # n = 60, 150; 30 kicks and none
    PYTHONPATH=. python benchmarks/time_model.py --quick    # n = 60, seed 0
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import tourplan as tp
from tourplan.energy import ENERGY_METHODS
from tourplan.models import TimeModel

MODELS = {"rate": TimeModel(speed=5, charge_rate=2),
          "swap": TimeModel(speed=5, swap_time=30),
          "swap+rate": TimeModel(speed=5, charge_rate=2, swap_time=30)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="n = 60, seed 0 only")
    ap.add_argument("--seeds", type=int, default=2)
    args = ap.parse_args(argv)
    sizes, seeds = ((60,), (0,)) if args.quick else ((60, 150), range(args.seeds))
    print("n  seed  model      kicks  length: s, duration, stops  duration: s, duration, stops")
    for n in sizes:
        for seed in seeds:
            inst = tp.Instance.paper(n=n, budget_pct=30, stations_pct=5, seed=seed)
            cov = tp.cover(inst.pois, inst.radius, method="fastcover+")
            pts = np.vstack([inst.start, cov.centres])
            order = tp.tour(pts, method="local-search").order
            for name, model in MODELS.items():
                for kicks in (0, 30):
                    cells = []
                    for objective in ("length", "duration"):
                        t = time.perf_counter()
                        res = ENERGY_METHODS.call("battery-search", inst, pts, order,
                                                  model=model, objective=objective,
                                                  max_rounds=kicks)
                        dt = time.perf_counter() - t
                        took = model.timing(inst, res.route).duration
                        stops = int(res.route.mask(tp.Kind.STATION).sum())
                        cells.append(f"{dt:6.2f} s {took:8.1f} s {stops:3d}")
                    print(f"{n:<3d} {seed:<5d} {name:<10s} {kicks:<5d}  {cells[0]}    {cells[1]}",
                          flush=True)


if __name__ == "__main__":
    main()
