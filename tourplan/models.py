"""Energy models as objects: where a robot recharges, how charge evolves, what a deficit is.

Every part of tourplan that depends on the energy model (the simulator, the
flights of a route, route export, plots, the minimum budget, relocation, the
report, the exact formulations, the energy methods) asks a model object from
:data:`MODELS` instead of testing its name.  A model says

- where the robot recharges (:meth:`EnergyModel.recharges`: a mask over a
  route's waypoints; the charge is full again on leaving them),
- how much energy a segment takes (:meth:`EnergyModel.energy`),
- how much one charge may spend (:meth:`EnergyModel.usable`),
- how a route is replayed (:meth:`EnergyModel.replay`, written once here for
  every model: the state of charge on arrival at each waypoint, the most
  energy spent between two charges, and the deficit),
- which energy methods plan for it (:attr:`EnergyModel.heuristic`,
  :attr:`EnergyModel.exact`), and whether its limit applies to each straight
  segment (:attr:`EnergyModel.per_segment`, the paper's model) or to each
  flight between charges.

Models
------
``"leg"`` (:class:`LegModel`, the paper's)
    Each straight segment between two waypoints must be ``<= B``: the robot
    is taken to leave every waypoint full.  Reserve and depot charging do not
    apply.
``"battery"`` (:class:`BatteryModel`, state of charge)
    The battery leaves ``s`` full (``B``), drains by the distance travelled, is
    refilled to ``B`` at a station waypoint, and must never go below
    ``inst.reserve * B``.  When ``inst.depot_charges`` a ``start`` waypoint
    in the middle of the route is a recharge at ``s`` too.

Adding a model is one registration (``docs/architecture.md``)::

    class Windy(BatteryModel):
        name = "windy"
        ...
    register_model(Windy())

Energies are compared with a slack of :data:`REL_SLACK` ``* B``, since a
planner and a replay may round the same distance differently.

>>> MODELS.names()
['leg', 'battery']
>>> MODELS["battery"].per_segment, MODELS["leg"].per_segment
(False, True)
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from .route import Kind, Route

__all__ = ["EnergyModel", "LegModel", "BatteryModel", "Replay", "MODELS", "register_model",
           "REL_SLACK", "LEG", "BATTERY"]

REL_SLACK = 1e-9
"""Relative slack of every energy comparison (``used <= usable + REL_SLACK * B``)."""


@dataclass(frozen=True, eq=False)
class Replay:
    """What replaying a route under a model found (see :meth:`EnergyModel.replay`).

    Attributes
    ----------
    soc
        Charge on arrival at each waypoint, before any recharge (it may go
        below 0 on an infeasible route).
    used
        Energy spent since the last recharge on arrival at each waypoint.
    worst
        The most energy spent between two recharges (``used.max()``).
    usable
        What one charge may spend under the model.
    deficit
        ``worst - usable`` when it exceeds the slack, else 0.
    at
        The waypoint where ``worst`` is reached (arrival).
    """

    soc: np.ndarray
    used: np.ndarray
    worst: float
    usable: float
    deficit: float
    at: int

    @property
    def feasible(self) -> bool:
        """True when no charge is overdrawn."""
        return self.deficit == 0.0


class EnergyModel:
    """Base class of the energy models; subclasses set the class attributes and rules.

    Attributes
    ----------
    name
        Registry name (``"leg"``, ``"battery"``).
    title
        One line saying what the model checks.
    heuristic
        Name of the default energy method planning for this model.
    exact
        Name of the exact energy method of this model.
    per_segment
        True when the limit applies to each straight segment (the robot leaves
        every waypoint full); False when it applies to each flight between
        recharges.
    """

    name: str = ""
    title: str = ""
    heuristic: str = ""
    exact: str = ""
    per_segment: bool = False

    # ------------------------------------------------------------ the rules
    def recharges(self, inst, route: Route) -> np.ndarray:
        """Boolean mask over the waypoints of ``route``: the robot leaves them full."""
        raise NotImplementedError

    def usable(self, inst) -> float:
        """What one charge may spend (in energy units: distance for both built-in models)."""
        raise NotImplementedError

    def energy(self, inst, segments: np.ndarray) -> np.ndarray:
        """Energy each segment takes (both built-in models: its length)."""
        return np.asarray(segments, dtype=float)

    def charge_nodes(self, inst) -> np.ndarray:
        """Points where a plan may recharge between flights: the stations (and ``s`` when
        the model lets the depot recharge mid-route)."""
        return np.asarray(inst.stations, dtype=float).reshape(-1, 2)

    # ------------------------------------------------------------ the replay (one for all)
    def replay(self, inst, route: Route, segments: np.ndarray | None = None) -> Replay:
        """Replay ``route``: charge on arrival at each waypoint, the most energy spent between
        two recharges and the deficit against :meth:`usable` (0 within :data:`REL_SLACK`).

        The robot leaves ``s`` full (``inst.budget``); on arrival at a waypoint
        :meth:`recharges` marks, the charge is full again for the next segment.
        """
        w = len(route)
        seg = route.segments() if segments is None else np.asarray(segments, dtype=float)
        e = self.energy(inst, seg) if w >= 2 else np.zeros(0)
        full = self.recharges(inst, route) if w else np.zeros(0, dtype=bool)
        used = np.zeros(w)
        since = 0.0
        for t in range(1, w):
            since += e[t - 1]
            used[t] = since
            if full[t]:
                since = 0.0
        B = float(inst.budget)
        usable = float(self.usable(inst))
        at = int(np.argmax(used)) if w else 0
        worst = float(used[at]) if w else 0.0
        deficit = worst - usable if worst > usable + REL_SLACK * B else 0.0
        return Replay(soc=B - used, used=used, worst=worst, usable=usable, deficit=deficit,
                      at=at)

    def problem(self, inst, route: Route, replay: Replay) -> str:
        """One line saying where ``route`` overdraws the charge (for an infeasible replay)."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<energy model {self.name!r}: {self.title}>"


class LegModel(EnergyModel):
    """The paper's per-leg model: every straight segment ``<= B``.

    References
    ----------
    A. Ghosh, A. Dutta, B. Sotolongo, "Minimalist Coverage and Energy-Aware
    Tour Planning for a Mobile Robot", section III (energy constraint).
    """

    name = "leg"
    title = "every straight segment <= B (the paper's per-leg model)"
    heuristic = "leg"
    exact = "exact-leg"
    per_segment = True

    def recharges(self, inst, route: Route) -> np.ndarray:
        # every waypoint but the bend points of a path around no-fly zones (a hop is <= B)
        return ~route.mask(Kind.VIA)

    def usable(self, inst) -> float:
        return float(inst.budget)

    def problem(self, inst, route: Route, replay: Replay) -> str:
        t = replay.at
        return (f"segment {t - 1} ({_wp(route, t - 1)} -> {_wp(route, t)}) is "
                f"{replay.worst:.6g} long, more than B = {inst.budget:.6g}")


class BatteryModel(EnergyModel):
    """State of charge: full at ``s``, drains by distance, refilled at stations, never below
    the reserve.  Mid-route passes through ``s`` recharge when ``inst.depot_charges``."""

    name = "battery"
    title = "state of charge >= reserve, refilled at stations (and s when depot_charges)"
    heuristic = "battery-search"
    exact = "exact-battery"
    per_segment = False

    def recharges(self, inst, route: Route) -> np.ndarray:
        full = route.mask(Kind.STATION).copy()
        if inst.depot_charges:
            full |= route.mask(Kind.START)
        return full

    def usable(self, inst) -> float:
        return float(inst.usable_budget)

    def charge_nodes(self, inst) -> np.ndarray:
        nodes = super().charge_nodes(inst)
        if inst.depot_charges:
            nodes = np.vstack([nodes, np.asarray(inst.start, dtype=float).reshape(1, 2)])
        return nodes

    def problem(self, inst, route: Route, replay: Replay) -> str:
        held = (f", usable {replay.usable:.6g} (reserve {inst.reserve:g})" if inst.reserve
                else "")
        return (f"the battery runs out before {_wp(route, replay.at)}: {replay.worst:.6g} "
                f"used since the last charge, B = {inst.budget:.6g}{held}")


class ModelRegistry:
    """Energy models by name: ``MODELS["battery"]``, ``MODELS.names()``, ``MODELS.get(x)``."""

    def __init__(self) -> None:
        self._models: dict[str, EnergyModel] = {}

    def register(self, model: EnergyModel) -> EnergyModel:
        key = model.name.lower()
        if not key:
            raise ValueError("an energy model needs a name")
        if key in self._models:
            raise ValueError(f"energy model {key!r} is already registered")
        self._models[key] = model
        return model

    def names(self) -> list[str]:
        """Registered model names, in registration order (the paper's first)."""
        return list(self._models)

    def get(self, model: str | EnergyModel, name: str = "model") -> EnergyModel:
        """The model object for a name or a model; ValueError listing the valid names."""
        if isinstance(model, EnergyModel):
            return model
        if isinstance(model, str) and model.lower() in self._models:
            return self._models[model.lower()]
        raise ValueError(f"unknown energy {name} {model!r}; valid: {', '.join(self.names())}")

    def __getitem__(self, name: str) -> EnergyModel:
        return self.get(name)

    def __contains__(self, name) -> bool:
        return isinstance(name, (str, EnergyModel)) and (
            isinstance(name, EnergyModel) or name.lower() in self._models)

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._models)

    def __repr__(self) -> str:
        return f"MODELS({', '.join(self.names())})"


MODELS = ModelRegistry()
"""The energy models by name (:class:`LegModel` ``"leg"``, :class:`BatteryModel` ``"battery"``)."""


def register_model(model: EnergyModel) -> EnergyModel:
    """Add an energy model to :data:`MODELS` (its ``name`` must be new)."""
    return MODELS.register(model)


def _wp(route: Route, t: int) -> str:
    w = route[t]
    return f"{w.kind.value} {w.index} ({w.x:.6g}, {w.y:.6g})"


LEG = register_model(LegModel())
"""The paper's per-leg model."""
BATTERY = register_model(BatteryModel())
"""The state-of-charge model."""
