"""Re-derive what a plan's bounds and optimality claims can be checked against, cheaply.

:func:`tourplan.simulate` verifies everything a plan claims about its route
(coverage, structure, lengths, legs, energy) but only *reads* the stages'
statuses and bounds: a heuristic result relabelled ``optimal`` with
``bound = cost`` looks like any proven one.  :func:`check_bounds` re-derives,
for each stage, a proven lower bound ``LB`` and (where a cheap heuristic
gives one) a feasible solution of cost ``UB``, and says what they prove:

- a claimed bound ``b`` (``b <= OPT``) is **verified** when ``b <= LB`` (then
  ``b <= LB <= OPT``) and **refuted** when ``b > UB`` (a solution of cost
  ``UB < b`` exists, so ``OPT <= UB < b``);
- a claimed ``optimal`` status with cost ``c`` (``c = OPT``; ``c`` itself is a
  verified feasible cost) is **verified** when ``c <= LB`` (then
  ``OPT <= c <= LB <= OPT``) and **refuted** when ``UB < c``;
- anything else is **not verified**: ``LB < b <= UB`` neither proves nor
  refutes a bound, and a claimed optimum between ``LB`` and ``UB`` may or may
  not be one.  A weak re-derived bound is no evidence against a claim.

The re-derivations (each a few seconds at most, bounded by ``time_limit``):

cover
    ``LB``: the packing bound (POIs pairwise more than ``2 r`` apart,
    ``formulations.disk_cover.lower_bound(method="packing")``);
    ``UB``: FastCover++'s cover of the POIs.
tour
    Over the start and the locations the tour stage ordered (the cover's
    centres when a relocation moved them afterwards): ``LB`` Held and Karp's
    1-tree bound (``formulations.tsp.lower_bound(method="one-tree")``), ``UB``
    a local-search tour.
plan
    ``LB``: :func:`formulations.plan_bound.lower_bound`, a bound on every plan
    of the instance whatever its locations; the plan's length below it is
    **refuted** (impossible), otherwise **verified** with the ratio length / LB.
energy
    ``LB``: the same 1-tree bound over the start and the plan's locations
    (every route that starts at ``s``, visits every location and returns is
    at least as long as the shortest tour through them, in every energy
    model); no ``UB`` (a cheaper energy-feasible route is not cheap to find),
    so an energy claim can be verified but not refuted here.

This module is a front end (it imports :mod:`formulations`); the core never
imports it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .checks import check_time_limit
from .results import Status

__all__ = ["BoundCheck", "check_bounds", "whole_plan_bound", "VERIFIED", "REFUTED",
           "NOT_VERIFIED"]

VERIFIED, REFUTED, NOT_VERIFIED = "verified", "REFUTED", "not verified"
_REL = 1e-9  # rounding slack of a re-derived bound / cost against a claimed one


@dataclass(frozen=True)
class BoundCheck:
    """One claim of a stage, what was re-derived for it and the verdict.

    Attributes
    ----------
    stage
        The stage (``"cover"``, ``"tour"``, ``"energy"``).
    claim
        What the stage claims: ``"bound 12"`` or ``"optimal, cost 23"``.
    verdict
        :data:`VERIFIED`, :data:`REFUTED` or :data:`NOT_VERIFIED`.
    reason
        What the re-derived numbers prove (one line).
    lower, upper
        The re-derived lower bound and feasible cost (None where none).
    """

    stage: str
    claim: str
    verdict: str
    reason: str
    lower: float | None = None
    upper: float | None = None

    def __str__(self) -> str:
        return f"{self.stage}: {self.claim}: {self.verdict} ({self.reason})"


def check_bounds(plan, *, time_limit: float | None = 10.0,
                 whole_plan: bool = False) -> list[BoundCheck]:
    """Check each stage's claimed bound and optimality against cheaply re-derived ones.

    Parameters
    ----------
    plan
        A :class:`~tourplan.plan.Plan` (check its route first with
        :func:`tourplan.simulate`: the costs are taken as the plan's verified
        ones).
    time_limit
        Seconds for each 1-tree bound (its value is valid when cut short).
    whole_plan
        Also check the plan's length against the bound on every plan of the
        instance (a ``"plan"`` row; ``tourplan check --bounds`` asks for it).

    Returns
    -------
    list of BoundCheck
        One per claimed bound and per claimed ``optimal`` status (a stage that
        claims neither has no entry).  See the module docstring for what each
        verdict proves.
    """
    time_limit = check_time_limit(time_limit)
    inst = plan.instance
    out: list[BoundCheck] = []
    start = np.asarray(inst.start, dtype=float).reshape(1, 2)
    for stage, res in plan.results.items():
        claims = _claims(res)
        if not claims:
            continue
        if stage == "cover":
            lower, lname, upper, uname = _cover(inst)
        elif stage in ("tour", "energy"):
            locs = plan.cover.centres if stage == "tour" and "relocate" in plan.results \
                and plan.cover is not None else plan.locations
            pts = np.vstack([start, np.asarray(locs, dtype=float).reshape(-1, 2)])
            if stage == "tour" and len(res.order) != len(pts) + 1:
                out += [BoundCheck(stage, c, NOT_VERIFIED, "the points it ordered are not in "
                                   "the plan") for c, _ in claims]
                continue
            # around no-fly zones, over the travel distances the plan was made with
            D = None if inst.zones is None else inst.travel(pts)
            lower, lname = _one_tree(pts, time_limit, D)
            upper, uname = _tour(pts, D) if stage == "tour" else (None, "")
        else:
            out += [BoundCheck(stage, c, NOT_VERIFIED, "no re-derivation for this stage")
                    for c, _ in claims]
            continue
        for claim, value in claims:
            out.append(_verdict(stage, claim, value, lower, lname, upper, uname,
                                optimal=claim.startswith("optimal")))
    if whole_plan and plan.length is not None:
        out.append(_whole_plan(plan, time_limit))
    return out


def _whole_plan(plan, time_limit) -> BoundCheck:
    """The plan's length against the bound on every plan (any locations): a length below it
    is impossible (REFUTED); otherwise the ratio says how far the plan may be from optimal."""
    from formulations.plan_bound import lower_bound

    lb = float(lower_bound(plan.instance, time_limit=time_limit).value)
    length = float(plan.length)
    claim = f"length {_num(length)}"
    if length < lb - _REL * max(1.0, lb):
        return BoundCheck("plan", claim, REFUTED, f"no plan is shorter than the whole-plan "
                          f"bound {_num(lb)}", lb)
    ratio = f", {length / lb:.3f} x it" if lb > 0 else ""
    return BoundCheck("plan", claim, VERIFIED, f"the whole-plan bound {_num(lb)} <= the "
                      f"length{ratio}", lb)


def _claims(res) -> list[tuple[str, float]]:
    claims = []
    if res.bound is not None:
        claims.append((f"bound {_num(res.bound)}", float(res.bound)))
    if res.status is Status.OPTIMAL and res.cost is not None:
        claims.append((f"optimal, cost {_num(res.cost)}", float(res.cost)))
    return claims


def _verdict(stage, claim, value, lower, lname, upper, uname, *, optimal) -> BoundCheck:
    tol = _REL * max(1.0, abs(value))
    what = "cost" if optimal else "bound"
    if value <= lower + tol:
        reason = (f"the {lname} {_num(lower)} >= the {what}"
                  + (", so the cost is optimal" if optimal else ", so the bound holds"))
        return BoundCheck(stage, claim, VERIFIED, reason, lower, upper)
    if upper is not None and upper < value - tol:
        reason = (f"{uname} found a solution of cost {_num(upper)} < the {what}, so "
                  + ("the cost is not optimal" if optimal else "no lower bound above it holds"))
        return BoundCheck(stage, claim, REFUTED, reason, lower, upper)
    between = f"{lname} {_num(lower)}" + (f", {uname} {_num(upper)}" if upper is not None
                                           else "")
    return BoundCheck(stage, claim, NOT_VERIFIED,
                      f"{between}: neither proves nor refutes it", lower, upper)


def whole_plan_bound(inst, model=None, deadline=None) -> tuple[float, str]:
    """``(value, name)``: a length no plan for ``inst`` can beat, whatever its locations.

    The one place the report's ``"plan"`` stage (plan length / bound) gets its
    bound: :func:`formulations.plan_bound.lower_bound` when that module is
    installed (it bounds every choice of locations, in ``model``), else the
    best bound available without it: the farthest-POI round trip.  Proof of
    the latter: a plan's route is a closed walk from ``s`` that passes within
    ``r`` of every POI ``p``, so it reaches a point ``q`` with ``|q p| <= r``
    and returns, and is at least ``2 |s q| >= 2 max(0, |s p| - r)`` long, in
    every energy model (charging detours only add length).
    """
    import importlib.util

    from .deadline import Deadline

    deadline = Deadline.of(deadline)
    best, name = 0.0, "farthest-POI round trip"
    if importlib.util.find_spec("formulations.plan_bound") is not None:
        from formulations import plan_bound

        left = deadline.remaining()
        part = deadline.child(left / 2) if np.isfinite(left) and inst.n <= CETSP_BNB_MAX \
            else deadline
        res = plan_bound.lower_bound(inst, model=model, time_limit=part)
        best, name = float(res), getattr(res, "method", None) or "plan bound"
        if inst.n <= CETSP_BNB_MAX and not deadline.expired():
            # the close-enough TSP optimum bounds every plan too: a route is a closed walk
            # from s within r_i of every POI, whatever the energy model adds to it
            from formulations import cetsp_bnb

            left = deadline.remaining()
            opt = cetsp_bnb.solve(inst.pois, inst.radius, inst.start, rtol=CETSP_BNB_RTOL,
                                  time_limit=left if np.isfinite(left) else CETSP_BNB_SECONDS)
            # its bound is certified (a finished search: the tour's length (1 - rtol))
            if float(opt.bound) > best:
                best, name = float(opt.bound), "close-enough TSP branch and bound"
        return best, name
    far = float(np.max(np.hypot(*(inst.pois - inst.start).T)) - inst.radii)
    return 2.0 * max(0.0, far), name


CETSP_BNB_MAX = 12
"""Up to this many POIs :func:`whole_plan_bound` also runs the close-enough TSP branch and
bound (:mod:`formulations.cetsp_bnb`), whose bound holds for every plan."""
CETSP_BNB_SECONDS = 10.0
"""Its time limit when the caller gives none."""
CETSP_BNB_RTOL = 1e-6
"""Its relative pruning tolerance (a finished search certifies its tour's length times
``1 - rtol``)."""


def _cover(inst):
    from formulations import disk_cover

    from .cover import cover

    lb = disk_cover.lower_bound(inst.pois, inst.radius, method="packing")
    method = "fastcover++" if inst.uniform_radius else "greedy"  # the grid covers need one r
    ub = cover(inst.pois, inst.radius, method)
    return float(lb.value), "packing bound", float(ub.cost), method


def _one_tree(pts, time_limit, D=None):
    """The 1-tree bound over ``pts``, or over their travel matrix ``D`` when given."""
    from formulations import tsp

    if len(pts) < 3:  # one location: the tour is there and back, exactly
        return float(2 * (np.hypot(*(pts[-1] - pts[0])) if D is None else D[0, -1])), \
            "tour length"
    lb = (tsp.lower_bound(pts, method="one-tree", time_limit=time_limit) if D is None else
          tsp.lower_bound(D, method="one-tree", metric="precomputed", time_limit=time_limit))
    return float(lb.value), "1-tree bound"


def _tour(pts, D=None):
    """A local-search tour over ``pts``, or over their travel matrix ``D`` when given."""
    from .tour import tour

    return float((tour(pts) if D is None else tour(D, metric="precomputed")).cost), \
        "local search"


def _num(x) -> str:
    x = float(x)
    return f"{int(x)}" if x.is_integer() else f"{x:.6g}"
