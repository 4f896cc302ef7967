"""A route split at its charging stops: the flights a robot makes on one charge each.

A *flight* runs from a charge (leaving ``s`` full, or a charging stop) to the
next charging stop or the final arrival at ``s``.  Where the robot recharges
is the energy model's rule (:meth:`tourplan.models.EnergyModel.recharges`, the
same the simulator replays): in the battery model the station waypoints, and
mid-route ``start`` waypoints when ``inst.depot_charges``; in the paper's leg
model every waypoint, so each flight is one straight segment.  Under a model with
a clock (the time model) each flight carries its times: take-off and landing
(seconds since the mission's take-off), flight and service seconds, and the
charge after landing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .models import MODELS, EnergyModel
from .route import Kind, Route

__all__ = ["Flight", "split_flights"]


@dataclass(frozen=True, eq=False)
class Flight:
    """One flight of a route, from one charge to the next.

    Attributes
    ----------
    start, stop
        Indices of its first and last waypoint in the route (both included:
        a charging stop ends one flight and starts the next).
    waypoints
        ``route[start:stop + 1]`` as a :class:`~tourplan.route.Route`.
    length
        Distance flown.
    energy
        Energy used under the model (both built-in models: the distance flown).
    charge_left
        Charge on landing, ``B - energy`` (the reserve ``reserve * B`` is part
        of it; it is ``>= reserve * B`` on a feasible battery-model route).
    from_kind, to_kind
        Kind of the first and last waypoint (``START`` or ``STATION``, and
        ``SERVICE`` only for a route that does not end at ``s``).
    start_time, end_time
        Seconds since the mission's take-off at take-off (after the charge that
        starts the flight) and on landing; None under a model without time.
    travel_time, service_time
        Seconds flying and serving locations on this flight (their sum is
        ``duration``); None without time.
    charge_time
        Seconds charging on landing, before the next flight (0 after the last one);
        None without time.
    """

    start: int
    stop: int
    waypoints: Route
    length: float
    energy: float
    charge_left: float
    from_kind: Kind
    to_kind: Kind
    start_time: float | None = None
    end_time: float | None = None
    travel_time: float | None = None
    service_time: float | None = None
    charge_time: float | None = None

    @property
    def duration(self) -> float | None:
        """Seconds from take-off to landing (None without time)."""
        return None if self.start_time is None else self.end_time - self.start_time

    @property
    def services(self) -> np.ndarray:
        """Indices of the service locations visited on this flight."""
        return self.waypoints.indices[self.waypoints.mask(Kind.SERVICE)]

    def __repr__(self) -> str:
        return (f"Flight(waypoints {self.start}-{self.stop}, {self.from_kind.value} -> "
                f"{self.to_kind.value}, {len(self.services)} services, length "
                f"{self.length:.6g}, charge left {self.charge_left:.6g})")

    def to_dict(self) -> dict:
        """JSON form: the route's waypoints ``start..stop``, the length flown (the energy
        used) and the services; the charge left follows from the instance's budget."""
        out = {"start": self.start, "stop": self.stop, "length": self.length,
               "from": self.from_kind.value, "to": self.to_kind.value,
               "services": self.services.tolist()}
        if self.start_time is not None:
            out.update(start_time=self.start_time, end_time=self.end_time,
                       travel_time=self.travel_time, service_time=self.service_time,
                       charge_time=self.charge_time)
        return out


def split_flights(inst, route: Route, model: str | EnergyModel = "battery") -> list[Flight]:
    """Split ``route`` at the waypoints where ``model`` recharges.

    Parameters
    ----------
    inst
        The instance (``budget``, and what the model's recharge rule reads,
        e.g. ``depot_charges``).
    route
        The route, e.g. ``plan.route``.
    model
        The energy model (an object of :data:`~tourplan.models.MODELS` or its
        name); default the battery model.

    Returns
    -------
    list of Flight
        In travel order; their lengths add up to the route's length.  Empty
        for a route of fewer than two waypoints.
    """
    model = MODELS.get(model)
    w = len(route)
    if w < 2:
        return []
    cuts = np.flatnonzero(model.recharges(inst, route)[1:-1]) + 1
    bounds = np.r_[0, cuts, w - 1]
    seg = route.segments()
    csum = np.r_[0.0, np.cumsum(seg)]
    esum = np.r_[0.0, np.cumsum(model.energy(inst, seg))]
    kinds = route.kinds()
    clock = model.timing(inst, route, seg)
    out = []
    for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True):
        # several charging stops in a row make zero-waypoint flights of a hop each
        length = float(csum[b] - csum[a])
        energy = float(esum[b] - esum[a])
        part = Route(route.codes[a:b + 1], route.indices[a:b + 1], route.points[a:b + 1])
        times = {} if clock is None else {
            "start_time": float(clock.depart[a]), "end_time": float(clock.arrive[b]),
            "travel_time": float(clock.travel[a:b].sum()),
            "service_time": float(clock.service[a + 1:b].sum()),
            "charge_time": float(clock.charge[b])}
        out.append(Flight(start=a, stop=b, waypoints=part, length=length, energy=energy,
                          charge_left=float(inst.budget - energy), from_kind=kinds[a],
                          to_kind=kinds[b], **times))
    return out
