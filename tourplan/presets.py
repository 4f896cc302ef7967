"""Named pipelines (presets): which method each stage runs, with which options.

``tp.plan(inst)`` runs :data:`DEFAULT_PRESET`; ``tp.plan(inst, preset="paper")``
runs the paper's Algorithm 4 exactly as published (FastCover+, Christofides,
per-leg routing, no relocation).  A preset is one entry of :data:`PRESETS`, so
changing what the default runs is one line there, and a user's own preset is
one :func:`register_preset` call.  Explicit arguments of :func:`tourplan.plan`
(``cover=``, ``tour=``, ``energy=``, ``relocate=``, ``model=``, the
``*_options``) override the preset's entries.

The cover method ``"auto"`` (the default preset's) is registered here: the
exact ILP cover when its candidate set fits the time it is given (the ILP
itself estimates that, :func:`formulations.disk_cover.solve`), and the
fewest disks of it and the greedy set cover otherwise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from types import MappingProxyType

from .cover import COVER_METHODS
from .cover.candidates import MAX_ENTRIES, estimate_entries
from .deadline import Deadline, DeadlineExpired
from .results import CoverResult, Status

__all__ = ["Preset", "PRESETS", "DEFAULT_PRESET", "register_preset", "get_preset", "auto_cover"]

AUTO_COVER_SECONDS = 2.0
"""Seconds the ``"auto"`` cover gives the ILP when the caller gives no time limit."""


@dataclass(frozen=True)
class Preset:
    """One named pipeline.

    Attributes
    ----------
    name
        Its name (``tp.plan(inst, preset=name)``, ``tourplan plan --preset NAME``).
    description
        One line for ``tourplan plan --help`` and the docs.
    cover, tour
        Method names (or callables) of the cover and tour stages.
    energy
        The energy method, or None for the model's heuristic (``model.heuristic``).
    model
        The energy model whose heuristic runs when ``energy`` is None
        (None: the leg model, as :func:`tourplan.plan` always had).
    relocate
        The relocation method, or None for no relocation stage.
    options
        ``{stage: {option: value}}``, given to a stage only while it runs the
        preset's own method (an explicit method gets only explicit options);
        explicit ``*_options`` entries win over these.
    """

    name: str
    description: str
    cover: str | Callable
    tour: str | Callable
    energy: str | Callable | None = None
    model: str | None = None
    relocate: str | Callable | None = None
    options: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "options", MappingProxyType(
            {k: MappingProxyType(dict(v)) for k, v in self.options.items()}))


PRESETS: dict[str, Preset] = {}
"""Every preset by name."""


def register_preset(preset: Preset, *, replace: bool = False) -> Preset:
    """Add ``preset`` to :data:`PRESETS` (``replace=True`` to change an existing one)."""
    if not isinstance(preset, Preset):
        raise TypeError(f"register_preset needs a Preset, got {type(preset).__name__}")
    if preset.name in PRESETS and not replace:
        raise ValueError(f"preset {preset.name!r} is already registered (replace=True changes it)")
    PRESETS[preset.name] = preset
    return preset


def get_preset(name: str | Preset) -> Preset:
    """The preset named ``name`` (a :class:`Preset` passes unchanged)."""
    if isinstance(name, Preset):
        return name
    if not isinstance(name, str) or name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; valid: {', '.join(PRESETS)}")
    return PRESETS[name]


@COVER_METHODS.register("auto")
def auto_cover(points, radius: float, *,
               time_limit: float | Deadline | None = AUTO_COVER_SECONDS) -> CoverResult:
    """Cover method ``"auto"``: the ILP cover within ``time_limit``, else the fewest disks found.

    Runs the exact ILP (``"ilp"``) with the time limit; it builds its candidate
    set only when its size estimate fits the time (otherwise it returns
    FastCover++'s cover at once).  When the ILP does not prove its cover
    optimal, the greedy set cover (milliseconds) is tried too and the cover
    with fewer disks is returned, with the ILP's bound.  On the paper's
    instances (n = 200 and 1000, B = 10 %, C = 7 %) the ILP proves its
    optimum in well under a second, and greedy is within a few disks of it.

    Parameters
    ----------
    points, radius
        The POIs and the disk radius.
    time_limit
        Seconds (or a :class:`~tourplan.deadline.Deadline`) for the ILP; default
        :data:`AUTO_COVER_SECONDS`.  None: the ILP without a limit.
    """
    deadline = Deadline.of(time_limit)
    exact = COVER_METHODS.call("ilp", points, radius, time_limit=deadline)
    if exact.status is Status.OPTIMAL or estimate_entries(points, radius) > MAX_ENTRIES:
        return exact  # proven, or too many candidates for greedy too (the ILP said so)
    try:  # on the same clock: building greedy's candidates can take minutes on dense inputs
        greedy = COVER_METHODS.call("greedy", points, radius, time_limit=deadline)
    except DeadlineExpired:
        return exact
    best = exact if exact.cost <= greedy.cost else greedy
    # a cover as small as the proven bound is optimal, whoever found it
    proved = exact.bound is not None and best.cost <= exact.bound
    return CoverResult(cost=best.cost, bound=exact.bound,
                       status=Status.OPTIMAL if proved else exact.status,
                       centres=best.centres, assignment=best.assignment, radius=radius)


PAPER = register_preset(Preset(
    "paper", "the paper's Algorithm 4: FastCover+, Christofides, per-leg routing (leg model)",
    cover="fastcover+", tour="christofides", energy=None, model="leg"))

DEFAULT = register_preset(Preset(
    "default", "the best flyable plan in a few seconds: ILP cover when it fits, local search, "
               "the close-enough TSP relocation, battery-search with the instance's reserve "
               "(battery model)",
    cover="auto", tour="local-search", energy=None, model="battery", relocate="cetsp",
    options={"cover": {"time_limit": AUTO_COVER_SECONDS},
             "relocate": {"time_limit": 3.0},
             "energy": {"time_limit": 3.0}}))

DEFAULT_PRESET = "default"
"""The preset :func:`tourplan.plan` runs when none is named."""
