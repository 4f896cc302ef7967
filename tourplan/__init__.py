"""tourplan: coverage and energy-aware tour planning for a mobile robot.

>>> import tourplan as tp
>>> inst = tp.Instance.paper(n=200, budget_pct=10, stations_pct=7, seed=0)
>>> plan = tp.plan(inst, preset="paper")     # FastCover+, Christofides, per-leg routing
>>> tp.simulate(plan, model="leg").feasible
True
>>> flyable = tp.plan(inst.replace(budget=20))  # the default: a plan in the battery model
>>> tp.simulate(flyable, model="battery").feasible
True
"""

from .cover import COVER_METHODS, cover
from .energy import ENERGY_METHODS
from .energy.budget import MinBudgetUnproven, diagnose, min_budget
from .errors import FormatError, InfeasibleError, MethodError, NoSolutionError, TourplanError
from .instance import Instance
from .io import load, save
from .mission import export
from .models import MODELS, EnergyModel, TimeModel, register_model
from .pipeline import PIPELINE, STAGES, State
from .plan import Plan, plan
from .presets import PRESETS, Preset
from .relocation import RELOCATE_METHODS, relocate
from .results import (
    BoundResult,
    CoverResult,
    EnergyResult,
    RelocateResult,
    Result,
    Status,
    TourResult,
)
from .route import Kind, Route, Waypoint
from .simulate import Simulation, simulate, simulate_route
from .tour import TOUR_METHODS, tour

__version__ = "0.1.0"

__all__ = [
    "Instance",
    "cover",
    "tour",
    "plan",
    "PRESETS",
    "Preset",
    "simulate",
    "simulate_route",
    "save",
    "load",
    "export",
    "Plan",
    "Simulation",
    "Route",
    "Waypoint",
    "Kind",
    "COVER_METHODS",
    "TOUR_METHODS",
    "ENERGY_METHODS",
    "Result",
    "CoverResult",
    "TourResult",
    "EnergyResult",
    "RelocateResult",
    "BoundResult",
    "Status",
    "TourplanError",
    "InfeasibleError",
    "FormatError",
    "MethodError",
    "NoSolutionError",
    "State",
    "relocate",
    "min_budget",
    "diagnose",
    "MinBudgetUnproven",
    "RELOCATE_METHODS",
    "STAGES",
    "PIPELINE",
    "MODELS",
    "TimeModel",
    "EnergyModel",
    "register_model",
]


def __getattr__(name):
    # tp.plot (tourplan.plot: plot_instance, plot_plan, save) is imported on first use, so
    # that `import tourplan` does not import matplotlib
    if name == "plot":
        import importlib

        return importlib.import_module(".plot", __name__)
    if name == "check_bounds":
        # a front end (it imports formulations): loaded on first use, like tp.plot
        from .bounds import check_bounds

        return check_bounds
    raise AttributeError(f"module 'tourplan' has no attribute {name!r}")
