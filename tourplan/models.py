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
``"time"`` (:class:`TimeModel`, time and charging)
    The battery model's recharge rule with ``B`` an energy, a segment of
    length ``d`` costing ``energy_per_metre * d``, and a clock: flight at
    ``speed``, ``service_time`` at each service location, and at each charge
    ``swap_time + refill / charge_rate`` (charged to full).  Its parameters
    make a model object (``TimeModel(speed=5, charge_rate=2)``), written in
    files as its :attr:`~EnergyModel.spec` (``"time(speed=5.0, charge_rate=2.0)"``),
    which :meth:`ModelRegistry.get` reads back.

Adding a model is one registration (``docs/architecture.md``)::

    class Windy(BatteryModel):
        name = "windy"
        ...
    register_model(Windy())

Energies are compared with a slack of :data:`REL_SLACK` ``* B``, since a
planner and a replay may round the same distance differently.

>>> MODELS.names()
['leg', 'battery', 'time']
>>> MODELS["battery"].per_segment, MODELS["leg"].per_segment
(False, True)
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from .checks import is_number
from .route import Kind, Route

__all__ = ["EnergyModel", "LegModel", "BatteryModel", "TimeModel", "Timing", "Replay", "MODELS",
           "register_model", "REL_SLACK", "LEG", "BATTERY", "TIME", "OBJECTIVES",
           "planned_model"]

OBJECTIVES = ("length", "duration")
"""What an energy method may minimise: the distance flown, or the mission's duration (a
model with a clock, :meth:`EnergyModel.timing`)."""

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
    objective
        What its energy methods minimise by default (one of :data:`OBJECTIVES`).
    timed
        True when the model has a clock (:meth:`timing`), so a plan can minimise duration.
    """

    name: str = ""
    title: str = ""
    heuristic: str = ""
    exact: str = ""
    per_segment: bool = False
    objective: str = "length"
    timed: bool = False

    # ------------------------------------------------------------ parameters
    @property
    def spec(self) -> str:
        """The model as a string that :meth:`ModelRegistry.get` reads back: its name, and
        its parameters where they differ from the registered model's
        (``"time(speed=5.0)"``).  What plan and result files store."""
        return self.name

    def configure(self, **params) -> EnergyModel:
        """A model of this kind with other parameters; a model without parameters takes none."""
        if params:
            raise ValueError(f"energy model {self.name!r} takes no parameters, got "
                             f"{', '.join(sorted(params))}")
        return self

    def timing(self, inst, route: Route, segments: np.ndarray | None = None) -> Timing | None:
        """The route's clock (:class:`Timing`), or None for a model without time."""
        return None

    def distance_instance(self, inst):
        """The instance whose ``budget`` is the distance one charge flies (the battery
        planners work in distance); ``inst`` itself when a segment's energy is its length."""
        return inst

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


@dataclass(frozen=True, eq=False)
class Timing:
    """The clock of a route under a model with time (see :meth:`TimeModel.timing`).

    Attributes
    ----------
    arrive
        Seconds since take-off at ``s`` on arrival at each waypoint.
    depart
        Seconds on leaving each waypoint (``arrive`` plus its service and charge).
    travel
        Seconds of flight of each segment.
    service
        Seconds of service (hover) at each waypoint (``service_time`` at a service
        location, else 0).
    charge
        Seconds of charging at each waypoint where the robot recharges (the swap
        time plus the energy refilled over the charge rate; 0 elsewhere, and at
        the first and last waypoint: the mission starts full and ends on landing).
    refill
        Energy put back at each waypoint.
    """

    arrive: np.ndarray
    depart: np.ndarray
    travel: np.ndarray
    service: np.ndarray
    charge: np.ndarray
    refill: np.ndarray

    @property
    def duration(self) -> float:
        """Seconds from take-off at ``s`` to the final landing there."""
        return float(self.arrive[-1]) if len(self.arrive) else 0.0

    @property
    def travel_time(self) -> float:
        return float(self.travel.sum())

    @property
    def service_time(self) -> float:
        return float(self.service.sum())

    @property
    def charge_time(self) -> float:
        return float(self.charge.sum())


class TimeModel(BatteryModel):
    """Time and charging: the battery model with ``B`` an energy and a clock.

    The robot leaves ``s`` full (charge ``B``, an energy), a segment of length
    ``d`` takes ``energy_per_metre * d`` and ``d / speed`` seconds, each service
    location ``service_time`` seconds, and each charge (at a station, or at a
    mid-route ``s`` when ``inst.depot_charges``) ``swap_time`` seconds plus the
    energy refilled over ``charge_rate``.  It always refills to ``B`` (full
    charge, as the battery model), never below the reserve ``inst.reserve * B``.

    Parameters
    ----------
    speed
        Flight speed in metres per second (finite, > 0).
    energy_per_metre
        Energy a metre of flight takes, in the unit of ``B`` (finite, > 0).
    charge_rate
        Energy per second a charge puts back (> 0; ``inf`` or None: charging takes
        no time beyond ``swap_time``).
    swap_time
        Seconds per charging stop whatever its energy (a battery swap, or the time
        to land and dock; finite, >= 0).
    service_time
        Seconds spent at each service location (hover, photograph; finite, >= 0).

    Examples
    --------
    >>> m = TimeModel(speed=5, charge_rate=2, service_time=3)
    >>> m.spec
    'time(speed=5.0, charge_rate=2.0, service_time=3.0)'
    >>> MODELS.get(m.spec).charge_rate
    2.0
    """

    name = "time"
    title = "state of charge in energy units, with flight, service and charging times"
    exact = ""  # the exact formulations minimise length only
    objective = "duration"
    timed = True
    _DEFAULTS = {"speed": 1.0, "energy_per_metre": 1.0, "charge_rate": None, "swap_time": 0.0,
                 "service_time": 0.0}

    def __init__(self, speed: float = 1.0, energy_per_metre: float = 1.0,
                 charge_rate: float | None = None, swap_time: float = 0.0,
                 service_time: float = 0.0):
        self.speed = _parameter("speed", speed, positive=True)
        self.energy_per_metre = _parameter("energy_per_metre", energy_per_metre, positive=True)
        self.charge_rate = (None if charge_rate is None or charge_rate == math.inf
                            else _parameter("charge_rate", charge_rate, positive=True))
        self.swap_time = _parameter("swap_time", swap_time)
        self.service_time = _parameter("service_time", service_time)

    def params(self) -> dict:
        """The parameters, by name."""
        return {k: getattr(self, k) for k in self._DEFAULTS}

    @property
    def spec(self) -> str:
        given = [f"{k}={v!r}" for k, v in self.params().items() if v != self._DEFAULTS[k]]
        return f"{self.name}({', '.join(given)})" if given else self.name

    def configure(self, **params) -> TimeModel:
        unknown = sorted(set(params) - set(self._DEFAULTS))
        if unknown:
            raise ValueError(f"energy model {self.name!r} takes no parameter(s) "
                             f"{', '.join(unknown)}; valid: {', '.join(self._DEFAULTS)}")
        return type(self)(**{**self.params(), **params})

    def energy(self, inst, segments: np.ndarray) -> np.ndarray:
        return self.energy_per_metre * np.asarray(segments, dtype=float)

    def distance_instance(self, inst):
        e = self.energy_per_metre
        return inst if e == 1.0 else inst.replace(budget=inst.budget / e)

    def weights(self) -> tuple[float, float]:
        """``(stop, leftover)``: the battery DP's duration weights, in metres of flight.

        Flying ``d`` metres takes ``d / v`` seconds and refilling it later
        ``k d / v`` more (``k = v e / charge_rate``); a stop takes ``swap_time``.
        Over a route the energy refilled is what was flown minus what is left on
        landing, so ``v * duration / (1 + k)`` is, up to constants, the length plus
        ``stop`` per charging stop plus ``leftover`` times the usable charge left
        at the end (metres): ``stop = v swap_time / (1 + k)``, ``leftover = k / (1 + k)``.
        """
        k = 0.0 if self.charge_rate is None else (
            self.speed * self.energy_per_metre / self.charge_rate)
        return self.speed * self.swap_time / (1.0 + k), k / (1.0 + k)

    def timing(self, inst, route: Route, segments: np.ndarray | None = None) -> Timing:
        """The clock of ``route``: flight, service and charging seconds at each waypoint.

        A charge refills what was spent since the previous one (to ``B``); the
        robot takes off full at ``s`` and the mission ends on the final landing,
        so neither end charges.
        """
        w = len(route)
        seg = route.segments() if segments is None else np.asarray(segments, dtype=float)
        travel = seg / self.speed if w >= 2 else np.zeros(0)
        service = np.where(route.mask(Kind.SERVICE), self.service_time, 0.0) if w else \
            np.zeros(0)
        full = self.recharges(inst, route).copy() if w else np.zeros(0, dtype=bool)
        if w:
            full[0] = full[-1] = False
        rep = self.replay(inst, route, seg)
        refill = np.where(full, rep.used, 0.0)
        rate = math.inf if self.charge_rate is None else self.charge_rate
        charge = np.where(full, self.swap_time + refill / rate, 0.0)
        stay = service + charge
        arrive = np.zeros(w)
        depart = np.zeros(w)
        for t in range(w):
            if t:
                arrive[t] = depart[t - 1] + travel[t - 1]
            depart[t] = arrive[t] + stay[t]
        if w:
            depart[-1] = arrive[-1]  # the mission ends on landing
        return Timing(arrive=arrive, depart=depart, travel=travel, service=service,
                      charge=charge, refill=refill)

    def __repr__(self) -> str:
        return f"<energy model {self.spec!r}: {self.title}>"


def planned_model(model, objective: str | None, method: str) -> tuple[EnergyModel, str]:
    """The model and objective an energy method of the battery kind plans for: ``model``
    must be the battery model or a kind of it, ``objective`` one of :data:`OBJECTIVES`
    (None: the model's own), and ``"duration"`` needs a model with a clock."""
    got = MODELS.get(model)
    if not MODELS.derives(got, BATTERY):
        raise ValueError(f"energy method {method!r} plans for the battery model and its kinds "
                         f"({', '.join(n for n in MODELS.names() if MODELS.derives(n, BATTERY))})"
                         f", not model {got.spec!r}")
    objective = got.objective if objective is None else objective
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    if objective == "duration" and not got.timed:
        raise ValueError(f"objective 'duration' needs a model with time (such as "
                         f"TimeModel(speed=...)); model {got.spec!r} has none")
    return got, objective


def _parameter(name: str, value, *, positive: bool = False) -> float:
    """A TimeModel parameter: a finite number, > 0 (``positive``) or >= 0."""
    if not is_number(value):
        raise TypeError(f"TimeModel.{name} must be a number, got {value!r:.60}")
    v = float(value)
    if not math.isfinite(v) or (v <= 0 if positive else v < 0):
        raise ValueError(f"TimeModel.{name} must be finite and {'> 0' if positive else '>= 0'}, "
                         f"got {v!r}")
    return v


_SPEC = re.compile(r"^\s*([\w-]+)\s*\((.*)\)\s*$", re.S)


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
        """The model object for a name, a spec (``"time(speed=5.0)"``, see
        :attr:`EnergyModel.spec`) or a model; ValueError listing the valid names."""
        if isinstance(model, EnergyModel):
            return model
        if isinstance(model, str) and model.lower() in self._models:
            return self._models[model.lower()]
        spec = _SPEC.match(model) if isinstance(model, str) else None
        if spec and spec.group(1).lower() in self._models:
            base = self._models[spec.group(1).lower()]
            params = {}
            for part in filter(None, (p.strip() for p in spec.group(2).split(","))):
                key, eq, value = part.partition("=")
                try:
                    params[key.strip()] = None if value.strip() == "None" else float(value)
                except ValueError:
                    eq = ""
                if not eq:
                    raise ValueError(f"energy {name} {model!r}: {part!r} is not "
                                     f"parameter=number") from None
            return base.configure(**params)
        raise ValueError(f"unknown energy {name} {model!r}; valid: {', '.join(self.names())}")

    def derives(self, model: str | EnergyModel, declared: str | EnergyModel) -> bool:
        """True when ``model`` is ``declared`` or a kind of it (a subclass keeps its recharge
        rule, so a method planning for ``declared`` may return it)."""
        try:
            got, base = self.get(model), self.get(declared)
        except (TypeError, ValueError):
            return False
        return got is base or isinstance(got, type(base))

    def __getitem__(self, name: str) -> EnergyModel:
        return self.get(name)

    def __contains__(self, name) -> bool:
        if isinstance(name, EnergyModel) or isinstance(name, str) and name.lower() in self._models:
            return True
        try:
            return isinstance(name, str) and self.get(name) is not None
        except (TypeError, ValueError):
            return False

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._models)

    def __repr__(self) -> str:
        return f"MODELS({', '.join(self.names())})"


MODELS = ModelRegistry()
"""The energy models by name (:class:`LegModel` ``"leg"``, :class:`BatteryModel` ``"battery"``,
:class:`TimeModel` ``"time"``)."""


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
TIME = register_model(TimeModel())
"""Time and charging with the default parameters (1 m/s, 1 energy unit per metre, charging
takes no time, no service time): ``TIME.configure(speed=...)`` or :class:`TimeModel` for others."""
