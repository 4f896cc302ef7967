"""Registries of methods by name, and the one contract every stage method is called through.

Each pipeline stage (cover, tour, relocate, energy) has a :class:`Registry`.
:meth:`Registry.call` is the stage contract: it

1. resolves the method (a registered name, a plugin's name, or a callable);
2. validates the options against the method's signature: an option the
   method does not name is a ``TypeError`` listing the ones it takes, for any
   input size (``seed`` and ``time_limit`` are common options: passed to the
   methods that name them, dropped for the others; ``time_limit`` must be
   None, a :class:`~tourplan.deadline.Deadline` or a number of seconds,
   finite and > 0, :func:`~tourplan.checks.check_time_limit`);
3. times the call and stamps the registry name and runtime on the result;
4. checks the result: its type, that cost and bound are finite numbers with
   ``bound <= cost`` (:data:`BOUND_TOL`), and, when the status says there is
   a solution, the stage's own check (every POI covered, one Hamiltonian
   cycle of the claimed length, a route that agrees with its order...).  A
   result that fails raises :class:`~tourplan.errors.MethodError`.

Plugins
-------
Packages outside ``tourplan`` (``formulations``, a user's own) register
methods lazily through the entry-point groups ``tourplan.cover``,
``tourplan.tour``, ``tourplan.relocate`` and ``tourplan.energy``
(``pyproject.toml``): the name is listed at once, the module is imported only
when the method is first used, so ``import tourplan`` never imports a solver
it does not need, and ``tourplan`` never imports ``formulations``.

Time limits
-----------
A method that names ``time_limit`` always receives a
:class:`~tourplan.deadline.Deadline` (or None when no limit was given): the
contract turns a number into ``Deadline.of(x)`` when the method is called, and
passes a Deadline on unchanged, so the stages of one :func:`tourplan.plan`
call share one deadline.  A method starts with ``deadline =
Deadline.of(time_limit)`` (which also accepts a number, for direct calls),
asks ``deadline.expired()`` in every loop that can run long and gives
``deadline.limit()`` to a solver with a limit of its own (HiGHS, OR-Tools).
On expiry it returns its best solution and bound with ``Status.TIME_LIMIT``
(``Status.NO_SOLUTION`` when it has none).
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from importlib.metadata import entry_points
from typing import Any

from .checks import is_finite_number
from .deadline import Deadline
from .errors import MethodError
from .results import Result, Status, Stopwatch

__all__ = ["Registry", "COMMON_OPTIONS", "BOUND_TOL", "check_result_numbers"]

COMMON_OPTIONS = ("seed", "time_limit")
"""Options every method accepts: passed to the methods whose signature names them."""

BOUND_TOL = 1e-9
"""Relative slack allowed in ``bound <= cost`` (``bound <= cost + BOUND_TOL * max(1, |cost|)``)."""


class Registry:
    """A name -> method table for one stage, and the contract its methods are called through.

    Parameters
    ----------
    kind
        What the registry holds, used in messages (``"cover method"``).
    stage_args
        Names of the arguments the stage itself supplies (positional first,
        then keyword): they are not options.
    result_type
        The result class every method must return.
    check
        ``check(result, *args, **stage_kwargs)``: the stage's own check of a
        result that carries a solution; raises :class:`MethodError`.
    group
        Entry-point group of plugin methods (``"tourplan.cover"``...).
    positional
        How many of ``stage_args`` are passed positionally (the rest by keyword).
    """

    def __init__(self, kind: str, *, stage_args: tuple[str, ...] = (),
                 result_type: type = Result, check: Callable | None = None,
                 group: str | None = None, positional: int | None = None):
        self.kind = kind
        self.stage_args = tuple(stage_args)
        self.positional = len(self.stage_args) if positional is None else positional
        self.result_type = result_type
        self.check = check
        self.group = group
        self._methods: dict[str, Callable[..., Any]] = {}
        self._lazy: dict[str, Any] | None = None

    # ------------------------------------------------------------- names
    def register(self, name: str, **declared) -> Callable[[Callable], Callable]:
        """Decorator registering a function under ``name`` (case-insensitive).

        ``declared`` are attributes set on the function that the stage reads,
        e.g. ``model="battery"``: the energy model an energy method plans for.
        """

        def deco(fn: Callable) -> Callable:
            key = name.lower()
            if key in self._methods:
                raise ValueError(f"{self.kind} {name!r} is already registered")
            self._methods[key] = fn
            fn.method_name = key
            for attr, value in declared.items():
                setattr(fn, attr, value)
            return fn

        return deco

    def _plugins(self) -> dict[str, Any]:
        if self._lazy is None:
            self._lazy = {}
            if self.group:
                for ep in entry_points(group=self.group):
                    self._lazy.setdefault(ep.name.lower(), ep)
        return self._lazy

    def resolve(self, method: str | Callable) -> tuple[str, Callable]:
        """Return ``(name, function)`` for a registered or plugin name, or a callable."""
        if callable(method):
            return getattr(method, "method_name", getattr(method, "__name__", "custom")), method
        if not isinstance(method, str):
            raise TypeError(f"{self.kind} must be a name or a callable, got {method!r}")
        key = method.lower()
        if key not in self._methods:
            ep = self._plugins().get(key)
            if ep is None:
                raise ValueError(
                    f"unknown {self.kind} {method!r}; valid: {', '.join(self.names())}")
            fn = ep.load()
            if key not in self._methods:  # loading may have registered it already
                self._methods[key] = fn
                fn.method_name = key
        return key, self._methods[key]

    def names(self) -> list[str]:
        """Registered and plugin names, sorted."""
        return sorted(set(self._methods) | set(self._plugins()))

    def __contains__(self, name: str) -> bool:
        return isinstance(name, str) and name.lower() in self.names()

    # ------------------------------------------------------------- options
    def options(self, fn: Callable) -> tuple[str, ...] | None:
        """Option names ``fn`` takes (None when it takes ``**kwargs``: anything goes)."""
        params = list(inspect.signature(fn).parameters.values())
        if any(p.kind is p.VAR_KEYWORD for p in params):
            return None
        positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY,
                                                      p.POSITIONAL_OR_KEYWORD)]
        skip = {p.name for p in positional[:self.positional]} | set(self.stage_args)
        return tuple(p.name for p in params
                     if p.name not in skip and p.kind is not p.VAR_POSITIONAL)

    def check_options(self, name: str, fn: Callable, options: dict) -> dict:
        """The options to pass to ``fn``: unknown ones raise TypeError listing the valid ones;
        the common options (:data:`COMMON_OPTIONS`) are dropped where ``fn`` has no use for them.
        A ``time_limit`` number becomes a :class:`~tourplan.deadline.Deadline` starting now
        (a string, NaN or a value ``<= 0`` is a ValueError); a Deadline passes unchanged."""
        if options.get("time_limit") is not None:
            options = {**options, "time_limit": Deadline.of(options["time_limit"])}
        accepted = self.options(fn)
        if accepted is None:
            return {k: v for k, v in options.items()
                    if k not in COMMON_OPTIONS or v is not None}
        unknown = sorted(k for k in options if k not in accepted and k not in COMMON_OPTIONS)
        if unknown:
            valid = ", ".join(sorted(set(accepted) | set(COMMON_OPTIONS))) or "none"
            raise TypeError(f"{self.kind} {name!r} takes no option(s) {', '.join(unknown)}; "
                            f"valid: {valid}")
        return {k: v for k, v in options.items() if k in accepted}

    # ------------------------------------------------------------- the contract
    def call(self, method: str | Callable, *args, **options) -> Result:
        """Run ``method`` under the stage contract (see the module docstring).

        ``args`` are the stage arguments (:attr:`stage_args`, in order); the
        rest are the method's options.
        """
        name, fn = self.resolve(method)
        pos, stage_kw = self._split(args)
        opts = self.check_options(name, fn, options)
        with Stopwatch() as sw:
            result = fn(*pos, **stage_kw, **opts)
        declared = getattr(fn, "model", None)
        got = getattr(result, "model", declared)
        # a method planning for a model may return a kind of it (the time model of battery)
        if declared is not None and got != declared and not _derives(got, declared):
            raise MethodError(f"{self.kind} {name!r} declares model {declared!r} but returned "
                              f"a result of model {result.model!r}")
        return self.accept(name, result, sw.elapsed, *args)

    def _split(self, args: tuple) -> tuple[tuple, dict]:
        """The stage arguments as ``(positional, keyword)`` for the method call."""
        return args[:self.positional], dict(zip(self.stage_args[self.positional:],
                                                args[self.positional:], strict=False))

    def accept(self, name: str, result, runtime: float, *args) -> Result:
        """Check a result returned by method ``name`` and stamp its name and runtime."""
        if not isinstance(result, self.result_type):
            raise MethodError(f"{self.kind} {name!r} returned {type(result).__name__}, "
                              f"not {self.result_type.__name__}")
        check_result_numbers(result, f"{self.kind} {name!r}")
        if result.status.has_solution and self.check is not None:
            pos, stage_kw = self._split(args)
            self.check(result, *pos, name=name, **stage_kw)
        return dataclasses.replace(result, runtime=runtime, method=name)


def _derives(model, declared) -> bool:
    from .models import MODELS

    return MODELS.derives(model, declared)


def check_result_numbers(result: Result, who: str) -> None:
    """Raise MethodError unless cost and bound are finite numbers with ``bound <= cost``."""
    if not isinstance(result.status, Status):
        raise MethodError(f"{who} returned status {result.status!r}, not a tourplan.Status")
    cost, bound = result.cost, result.bound
    if result.status.has_solution:
        if not is_finite_number(cost):
            raise MethodError(f"{who} claims a solution ({result.status.value}) but its cost "
                              f"is {cost!r}")
        if cost < 0:
            raise MethodError(f"{who} returned a negative cost {cost!r}")
    if bound is not None:
        if not is_finite_number(bound):
            raise MethodError(f"{who} returned bound {bound!r}; a bound must be a finite number")
        if result.status.has_solution and bound > cost + BOUND_TOL * max(1.0, abs(cost)):
            raise MethodError(f"{who} returned bound {bound!r} above its cost {cost!r}")
