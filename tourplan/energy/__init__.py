"""Stage 3: route each leg of the tour so that the robot never runs out of energy.

Methods are registered in :data:`ENERGY_METHODS`; see ``docs/models.md`` for
the two energy models.
"""

from __future__ import annotations

# importing the modules registers battery, battery-search, leg and leg-astar
from . import battery, battery_search, leg  # noqa: F401
from .base import ENERGY_METHODS, StationGraph, station_graph

__all__ = ["ENERGY_METHODS", "StationGraph", "station_graph"]
