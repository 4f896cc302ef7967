import os
import shutil
from pathlib import Path

import matplotlib
import pytest
from hypothesis import HealthCheck, settings

import tourplan as tp

matplotlib.use("Agg")

settings.register_profile(
    "default", deadline=None, suppress_health_check=[HealthCheck.too_slow], print_blob=True
)
settings.register_profile("ci", parent=settings.get_profile("default"), derandomize=True)
settings.load_profile("ci" if os.environ.get("CI") else "default")

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
"""examples/: pois.csv (30 POIs), stations.csv, instance.json (both, r = 1, B = 4.5)."""


# Shared instances.  Instances and plans are frozen, their arrays read-only: one per session.
@pytest.fixture(scope="session")
def paper_instance() -> tp.Instance:
    """The paper's default setup: n = 200, B = 10 %, C = 7 %, seed 0 (``tourplan demo``)."""
    return tp.Instance.paper(n=200, budget_pct=10, stations_pct=7, seed=0)


@pytest.fixture(scope="session")
def paper_plan(paper_instance) -> tp.Plan:
    """The paper's pipeline on :func:`paper_instance` (fastcover+, christofides, leg)."""
    return tp.plan(paper_instance, preset="paper")


@pytest.fixture(scope="session")
def example_instance() -> tp.Instance:
    """examples/instance.json: the 30-POI yard of docs/cli.md."""
    return tp.load(EXAMPLES / "instance.json")


@pytest.fixture
def examples(tmp_path, monkeypatch) -> Path:
    """A copy of examples/ in a temporary folder, which becomes the working directory."""
    for f in EXAMPLES.iterdir():
        shutil.copy(f, tmp_path / f.name)
    monkeypatch.chdir(tmp_path)
    return tmp_path
