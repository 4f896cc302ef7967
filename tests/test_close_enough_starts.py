"""The close-enough TSP heuristic's starts (tourplan.relocation.close_enough)."""

import numpy as np

import tourplan as tp
from tourplan.relocation.close_enough import RADIUS_SHRINK, _cover_start, solve_cetsp


def _boundary_cover(seed=0, n=12):
    """An instance and a cover with one location per POI exactly r away from it (on the
    boundary, as an ILP cover's candidate points are)."""
    rng = np.random.default_rng(seed)
    pois = rng.uniform(0, 20, (n, 2))
    r = 1.0
    th = rng.uniform(0, 2 * np.pi, n)
    X = pois + r * np.c_[np.cos(th), np.sin(th)]
    inst = tp.Instance(pois=pois, radius=r, start=np.array([10.0, 10.0]), budget=1e6)
    return inst, X, np.arange(n)


def test_a_cover_on_the_disks_boundaries_is_a_start():
    # before: a location r away from its POI (up to rounding) was refused as outside the
    # shrunk radius, so the search never started from the cover
    inst, X, a = _boundary_cover()
    stops = _cover_start(inst, X, a)
    assert stops is not None
    (S, reps), = stops
    d = np.hypot(*(S - inst.pois[reps]).T)
    assert (d <= inst.radius * (1 - RADIUS_SHRINK)).all()  # pulled into the disks


def test_a_cover_that_does_not_cover_is_no_start():
    inst, X, a = _boundary_cover()
    X = X.copy()
    X[3] = inst.pois[3] + [1.01, 0.0]
    assert _cover_start(inst, X, a) is None


def test_the_search_from_a_boundary_cover_meets_every_disk():
    inst, X, a = _boundary_cover(1)
    tour = solve_cetsp(inst.pois, inst.radius, inst.start, seed=0, iterations=30,
                       stops=_cover_start(inst, X, a))
    pts = np.vstack([inst.start, tour.points, inst.start])
    A, B = pts[:-1], pts[1:]
    for p in inst.pois:
        AB = B - A
        t = np.clip(np.einsum("ij,ij->i", p - A, AB) / np.maximum((AB ** 2).sum(1), 1e-300), 0, 1)
        assert np.hypot(*(A + t[:, None] * AB - p).T).min() <= inst.radius
