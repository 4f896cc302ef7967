"""The ``tourplan`` command line.

Every command prints a short human summary; ``--out`` writes a file that
``tp.load`` reads back and ``--plot`` a PNG.  Names, files, options and output
paths are checked before any work.  Exit status (docs/cli.md):

0
    success (``check``: the plan is feasible in its model)
1
    error: a bad file, a bad value, a method that failed; one line on stderr
2
    usage: unknown command or option, a missing argument (argparse), a value of the
    wrong type or range (``--show -1``, ``--tour-option kicks=-5``); one line
3
    infeasible: no plan exists in the energy model (``plan``), or the plan
    replayed by ``check`` is infeasible or inconsistent (``--bounds``: a
    claimed bound or optimum refuted)
4
    no solution within the time limit (``--time-limit`` too short)
130
    interrupted (Ctrl-C or SIGTERM), one line on stderr

Errors never print a traceback.  A closed pipe (``tourplan demo | head -1``)
ends the command quietly with status 0.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import os
import sys
from pathlib import Path

from . import __version__, geo
from .checks import check_time_limit
from .cover import COVER_METHODS
from .deadline import Deadline
from .energy import ENERGY_METHODS
from .errors import FormatError, InfeasibleError, NoSolutionError, TourplanError
from .geometry import radius_text
from .instance import Instance
from .interrupt import EXIT_INTERRUPTED, INTERRUPTED_MESSAGE, quiet_broken_pipe, supervised
from .models import MODELS
from .presets import DEFAULT_PRESET, PRESETS
from .tour import TOUR_METHODS

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_INFEASIBLE, EXIT_NO_SOLUTION = 0, 1, 2, 3, 4
PAPER_KEYS = {"n": int, "budget": float, "stations": float, "seed": int}
DEMO_BATTERY_PLOT = "tourplan-demo-battery.png"
DEMO_PLOT = "tourplan-demo.png"
CSV_SUFFIXES = (".csv", ".tsv", ".txt")
REGISTRIES = {"cover": COVER_METHODS, "tour": TOUR_METHODS, "energy": ENERGY_METHODS}


class UsageError(ValueError):
    """A command line that cannot work (exit 1 with one line, like any bad value)."""


class OptionValueError(UsageError):
    """An option value of the wrong type or range, e.g. ``--tour-option kicks=-5``: a usage
    error (exit 2, one line naming the option and the value, like argparse's own)."""


class Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (``tourplan plan: error: ...``), exit 2."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {' '.join(message.split())} "
                              f"(see {self.prog} --help)\n")


# --------------------------------------------------------------------------- parsing helpers
def parse_paper(spec: str) -> Instance:
    """``"n=200,budget=10,stations=7,seed=0"`` -> ``Instance.paper(...)`` (any subset of keys)."""
    values = {}
    for part in filter(None, (p.strip() for p in spec.split(","))):
        key, eq, val = part.partition("=")
        key = key.strip()
        if not eq or key not in PAPER_KEYS:
            raise UsageError(f"--paper: expected key=value with keys {', '.join(PAPER_KEYS)}, "
                             f"got {part!r}")
        try:
            values[key] = PAPER_KEYS[key](val)
        except ValueError:
            raise UsageError(f"--paper: {key} must be {PAPER_KEYS[key].__name__}, "
                             f"got {val!r}") from None
    return Instance.paper(n=values.get("n", 200), budget_pct=values.get("budget", 10.0),
                          stations_pct=values.get("stations", 7.0), seed=values.get("seed", 0))


def parse_point(text: str) -> tuple[float, float]:
    """``"x,y"`` -> ``(x, y)``."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return float(parts[0]), float(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y (two numbers), got {text!r}") from None


def parse_option(text: str) -> tuple[str, object]:
    """``key=value`` with the value read as JSON (numbers, true/false, null) or else as text."""
    key, eq, raw = text.partition("=")
    key = key.strip().replace("-", "_")
    if not eq or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"expected key=value, got {text!r}")
    try:
        value = json.loads(raw)
    except ValueError:
        value = raw
    if isinstance(value, float) and value != value:
        raise argparse.ArgumentTypeError(f"{key}: NaN is not an option value")
    return key, value


def time_limit_arg(text: str) -> Deadline:
    """``--time-limit SECONDS``: one :class:`~tourplan.deadline.Deadline` for the whole
    command, started when the command line is parsed (every stage and solver of the
    command shares it)."""
    try:
        return Deadline(check_time_limit(float(text), "--time-limit"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def positive_arg(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (x > 0 and x < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return x


def count_arg(text: str) -> int:
    """An integer >= 0 (``--show``, ``--seed``)."""
    try:
        x = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if x < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return x


_TYPE_NAMES = {"int": int, "float": float, "bool": bool, "str": str, "None": type(None)}


def _option_types(param: inspect.Parameter) -> set[type] | None:
    """The types a keyword option takes, from its annotation (else its default's type);
    None where neither tells."""
    ann = param.annotation
    if isinstance(ann, str):
        names = [t.strip() for t in ann.split("|")]
        if all(t in _TYPE_NAMES for t in names):
            return {_TYPE_NAMES[t] for t in names}
        return None
    if ann is not inspect.Parameter.empty:
        import typing

        args = typing.get_args(ann) or (ann,)
        types = {type(None) if a is None else a for a in args}
        return types if types <= set(_TYPE_NAMES.values()) else None
    default = param.default
    if default is inspect.Parameter.empty or default is None:
        return None
    return {type(default)} if type(default) in _TYPE_NAMES.values() else None


def check_option_value(flag: str, key: str, value, types: set[type] | None) -> None:
    """Refuse (OptionValueError, exit 2) a ``KEY=VALUE`` whose value is not of the option's
    type; integer options are counts (or seeds): a negative one is refused."""
    where = f"{flag} {key}={value if isinstance(value, str) else json.dumps(value)}"
    if key == "time_limit":
        try:
            check_time_limit(value, f"{flag} time_limit")
        except (TypeError, ValueError) as exc:
            raise OptionValueError(str(exc)) from None
        return
    if types is None or (value is None and type(None) in types):
        return
    if isinstance(value, bool):
        ok = bool in types
    elif isinstance(value, int):
        ok = bool(types & {int, float})
        if ok and int in types and value < 0:
            raise OptionValueError(f"{where}: expected an integer >= 0")
    elif isinstance(value, float):
        ok = float in types and math.isfinite(value)
    else:
        ok = type(value) in types
    if not ok:
        wanted = " or ".join(
            {int: "an integer >= 0", float: "a number", bool: "true or false", str: "text",
             type(None): "null"}[t] for t in (int, float, bool, str, type(None)) if t in types)
        raise OptionValueError(f"{where}: expected {wanted}")


def check_option_values(stage: str, name: str, options: dict, flag: str) -> None:
    """Check each option's value against the method's signature (see check_option_value)."""
    key, fn = REGISTRIES[stage].resolve(name)
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return
    for opt, value in options.items():
        if opt in params or opt == "time_limit":  # (the registry names unknown options)
            types = _option_types(params[opt]) if opt in params else None
            check_option_value(flag, opt, value, types)


def is_csv(path) -> bool:
    return Path(path).suffix.lower() in CSV_SUFFIXES


def check_output(path, what: str) -> None:
    """Refuse, before any work, an output path that cannot be written."""
    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{what} {path}: is a directory; give a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"{what} {path}: directory {parent} "
                         + ("is not a directory" if parent.exists() else "does not exist"))
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise UsageError(f"{what} {path}: not writable")
    if p.exists() and not p.is_file():
        raise UsageError(f"{what} {path}: exists and is not a regular file")


def check_plot_path(path, what: str) -> None:
    """Refuse a plot name whose suffix matplotlib cannot write (before any work)."""
    from matplotlib.backend_bases import FigureCanvasBase

    kinds = FigureCanvasBase.get_supported_filetypes()
    suffix = Path(path).suffix.lstrip(".").lower()
    if suffix not in kinds:
        raise UsageError(f"{what} {path}: give a file name ending in .png, .pdf or .svg "
                         f"(or another suffix matplotlib writes: {', '.join(sorted(kinds))})")


def same_file(a, b) -> bool:
    """Whether paths ``a`` and ``b`` name one file (resolved, or the same inode)."""
    pa, pb = Path(a), Path(b)
    try:
        if pa.resolve() == pb.resolve():
            return True
        return pa.exists() and pb.exists() and os.path.samefile(pa, pb)
    except OSError:
        return False


def check_outputs(outputs: dict, inputs=(), plots=()) -> None:
    """Check every output path before any work (:func:`check_output`, and
    :func:`check_plot_path` for the flags in ``plots``): none may be an input of the
    command, nor the path of another output.  ``outputs`` maps a flag to its path (or None)."""
    seen: dict[str, str] = {}
    for flag, path in outputs.items():
        if path is None:
            continue
        check_output(path, flag)
        for given in filter(None, inputs):
            if same_file(path, given):
                raise UsageError(f"{flag} {path}: is an input of this command; writing it would "
                                 f"overwrite it, give another file name")
        for other, other_path in seen.items():
            if same_file(path, other_path):
                raise UsageError(f"{flag} {path}: is also the file of {other}; give two names")
        if flag in plots:
            check_plot_path(path, flag)
        seen[flag] = path


def check_input(path, what: str) -> None:
    p = Path(path)
    if not p.exists():
        raise UsageError(f"{what} {path}: no such file")
    if p.is_dir():
        raise UsageError(f"{what} {path}: is a directory, not a file")


def check_method(stage: str, name: str, options: dict, flag: str | None = None,
                 given: dict | None = None) -> None:
    """Resolve a method name and check its options (TypeError/ValueError list the valid ones);
    the values of ``given`` (the ones from ``flag`` KEY=VALUE) are checked by type too."""
    reg = REGISTRIES[stage]
    key, fn = reg.resolve(name)
    if flag is not None and given:
        check_option_values(stage, name, given, flag)
    reg.check_options(key, fn, options)


def takes(stage: str, name: str, option: str) -> bool:
    reg = REGISTRIES[stage]
    key, fn = reg.resolve(name)
    accepted = reg.options(fn)
    return accepted is None or option in accepted


# --------------------------------------------------------------------------- reading inputs
def _not_a_plan(obj, path):
    from .plan import Plan

    if isinstance(obj, Plan):
        raise UsageError(f"{path} is a saved plan, not an instance: replay it with `tourplan "
                         f"check {path}`, or write its instance with `tourplan instance {path} "
                         f"--out inst.json` and plan that")
    if not isinstance(obj, Instance):
        raise UsageError(f"{path} holds a {type(obj).__name__}, not an instance")
    return obj


def read_instance(args, *, allow_plan: bool = False) -> Instance:
    """The instance a command works on: a file (JSON, or a POI CSV with --radius/--budget),
    or --paper; --radius/--budget/--stations/--start override an instance file's values."""
    from .io import load, read_points_table

    paper = getattr(args, "paper", None)
    if paper is not None:
        if args.file:
            raise UsageError("give either an instance file or --paper, not both")
        inst = parse_paper(paper)
    elif not args.file:
        raise UsageError("give an instance file (JSON), a POI CSV with --radius and --budget, "
                         "or --paper n=...,budget=...,stations=...")
    elif is_csv(args.file):
        check_input(args.file, "POI file")
        # per-POI radii: --radius-col, or a 'radius' column (the table is read once, here)
        pois = (_poi_table(args) if getattr(args, "radius", None) is None
                and getattr(args, "radius_col", None) is None else None)
        radii = getattr(args, "radius_col", None) is not None or (
            pois is not None and pois.radii is not None)
        missing = [f"--{k}" for k in ("radius", "budget") if getattr(args, k, None) is None
                   and not (k == "radius" and radii)]
        if missing:
            raise UsageError(f"{args.file} is a CSV of POIs: give {' and '.join(missing)} to "
                             f"make an instance of it (or, for per-POI radii, a 'radius' "
                             f"column or --radius-col)")
        try:
            return _with_extras(_instance_from_csv(args, pois), args)
        except (FormatError, UsageError):
            raise
        except ValueError as exc:  # name the files the values came from
            files = args.file + (f" and {args.stations}" if args.stations else "")
            raise UsageError(f"{files}: {exc}") from None
    else:
        check_input(args.file, "instance file")
        obj = load(args.file)
        if allow_plan and not isinstance(obj, Instance) and hasattr(obj, "instance"):
            inst = obj.instance
        else:
            inst = _not_a_plan(obj, args.file)
    changes = {}
    for key in ("radius", "budget", "start", "name"):
        if getattr(args, key, None) is not None:
            changes[key] = getattr(args, key)
    if getattr(args, "stations", None):
        check_input(args.stations, "stations file")
        table = read_points_table(args.stations, what="stations", allow_empty=True)
        if table.lonlat and inst.crs is None:
            raise UsageError(f"{args.stations} holds longitude/latitude but the instance has "
                             f"no CRS (planar coordinates)")
        changes["stations"] = (geo.project(table.points, inst.crs) if table.lonlat
                               else table.points)
    if getattr(args, "crs", None) is not None:
        raise UsageError("--crs applies to CSV input; an instance file keeps its own CRS")
    return _with_extras(inst.replace(**changes) if changes else inst, args)


def _poi_table(args):
    """The POI CSV of ``args.file``, its columns chosen by --x-col/--y-col/--id-col/--radius-col
    or by the header's names."""
    from .io import read_points_table

    return read_points_table(args.file, what="POIs", x_col=getattr(args, "x_col", None),
                             y_col=getattr(args, "y_col", None),
                             id_col=getattr(args, "id_col", None),
                             radius_col=getattr(args, "radius_col", None))


def _instance_from_csv(args, pois=None) -> Instance:
    """The instance of a POI CSV (and a stations CSV): columns by header name
    (:func:`tourplan.io.read_points_table`); longitude/latitude columns, or ``--crs``
    naming a geographic CRS, are projected (:meth:`Instance.from_lonlat`, to ``--crs``
    when it names a projected CRS, else to the UTM zone of the POIs); x, y columns
    with ``--crs`` naming a projected CRS are kept in it."""
    from .io import read_points_table

    pois = _poi_table(args) if pois is None else pois
    stations = (read_points_table(args.stations, what="stations", allow_empty=True)
                if args.stations else None)
    crs = getattr(args, "crs", None)
    crs_geographic = False
    if crs is not None:
        crs = geo.check_crs(crs, "--crs", projected=False)
        crs_geographic = not geo.is_projected(crs)
        if crs_geographic and crs != geo.LONLAT_CRS:
            raise UsageError(f"--crs {crs}: the geographic CRS tourplan reads is "
                             f"{geo.LONLAT_CRS} (WGS84 longitude/latitude)")
    # --radius, one for every POI, wins over a radius column
    radius = args.radius if args.radius is not None or pois.radii is None else pois.radii
    kw = dict(radius=radius, budget=args.budget, poi_ids=pois.ids,
              name=args.name if args.name is not None else Path(args.file).stem)
    if pois.lonlat or crs_geographic:
        if stations is not None and stations.header and not stations.lonlat:
            raise UsageError(f"{args.stations}: columns {stations.columns} while the POIs are "
                             f"longitude/latitude; give the stations in lon, lat too")
        if stations is not None and not stations.lonlat:
            geo.check_lonlat(stations.points, args.stations)
        if not pois.lonlat:
            geo.check_lonlat(pois.points, args.file, pois.columns)
        return Instance.from_lonlat(pois.points,
                                    stations.points if stations is not None else None,
                                    start=args.start, crs=None if crs_geographic else crs,
                                    **kw)
    if stations is not None and stations.lonlat:
        raise UsageError(f"{args.stations} holds longitude/latitude but {args.file} holds "
                         f"{pois.columns[0]}, {pois.columns[1]}: give both in the same "
                         f"coordinates")
    if stations is not None:
        kw["stations"] = stations.points
    if args.start is not None:
        kw["start"] = args.start
    return Instance(pois=pois.points, crs=crs, **kw)


def _with_extras(inst: Instance, args) -> Instance:
    changes = {}
    if getattr(args, "zones", None):
        import numpy as np

        from .zones import Zones, read_zones

        check_input(args.zones, "zones file")
        polys = read_zones(args.zones)
        try:
            zones = Zones(polys, where=f"{args.zones}: zones")
            if inst.crs is not None:  # a geographic instance: the zones are lon/lat
                geo.check_lonlat(np.vstack([np.asarray(p.exterior.coords) for p in polys]),
                                 args.zones)
                zones = zones.map(lambda xy: geo.project(xy, inst.crs))
        except ValueError as exc:
            raise UsageError(f"--zones {args.zones}: {exc}") from None
        changes["zones"] = zones
        changes["zone_buffer"] = inst.zone_buffer
    if getattr(args, "zone_buffer", None) is not None:
        changes["zone_buffer"] = args.zone_buffer
    if getattr(args, "reserve", None) is not None:
        changes["reserve"] = args.reserve
    if getattr(args, "depot_charges", False):
        changes["depot_charges"] = True
    return inst.replace(**changes) if changes else inst


def read_plan(path):
    from .io import load
    from .plan import Plan

    check_input(path, "plan file")
    obj = load(path)
    if isinstance(obj, Instance):
        raise UsageError(f"{path} is an instance, not a plan: make a plan with `tourplan plan "
                         f"{path} --out plan.json`")
    if not isinstance(obj, Plan):
        raise UsageError(f"{path} holds a {type(obj).__name__}, not a plan")
    return obj


# --------------------------------------------------------------------------- output
def describe(inst: Instance) -> str:
    lo, hi = inst.pois.min(axis=0), inst.pois.max(axis=0)
    extra = (f", reserve {inst.reserve:g}" if inst.reserve else "") + (
        ", s charges" if inst.depot_charges else "")
    return (f"instance: {inst.name or '(unnamed)'}\n"
            f"  {inst.n} POIs in [{lo[0]:.3g}, {hi[0]:.3g}] x [{lo[1]:.3g}, {hi[1]:.3g}], "
            f"radius r = {radius_text(inst.radius)}\n"
            f"  {inst.k} charging stations, budget B = {inst.budget:.4g}, "
            f"start s = ({inst.start[0]:g}, {inst.start[1]:g}){extra}"
            + (f"\n  coordinates in metres, CRS {inst.crs:.60}" if inst.crs else "")
            + (f"\n  {len(inst.zones)} no-fly zone(s), buffer {inst.zone_buffer:g}"
               if inst.zones is not None else ""))


def simulations(p, instance=None, model=None) -> dict:
    """The plan replayed under every model, by name; under the model of its name, the plan's
    own (its parameters, a TimeModel's) or ``model`` (given on the command line)."""
    from .simulate import simulate

    own = {m.name: m for m in (p.model, model) if m is not None}
    # a model with time only when the plan's or the one given has it (its defaults say nothing)
    names = [n for n in MODELS if n in own or not MODELS[n].timed]
    return {name: simulate(p, own.get(name, name), instance=instance) for name in names}


def print_simulations(p, sims) -> None:
    B = p.instance.budget
    for model, sim in sims.items():
        if sim.max_between_charges == sim.max_between_charges:  # not NaN
            ratio = sim.max_between_charges / B
            detail = (f" (longest segment {sim.max_segment:.3f}, most travelled between charges "
                      f"{sim.max_between_charges:.2f} = {ratio:.2f} B)")
        else:
            detail = ""
        print(f"simulation, {model} model: {'feasible' if sim.feasible else 'INFEASIBLE'}"
              + detail + ("" if sim.duration is None else f", duration {sim.duration:.1f} s"))


def print_plan(p) -> None:
    print(p.summary())
    print_simulations(p, simulations(p))


TIME_ARGS = {"speed": "speed", "energy_per_metre": "energy-per-metre",
             "charge_rate": "charge-rate", "swap_time": "swap-time",
             "service_time": "service-time"}
"""The time model's parameters (:class:`~tourplan.models.TimeModel`) and their options."""


def model_arg(args):
    """The energy model of ``--model`` with the time model's parameters given (``--speed``,
    ...): a model object, its name, or None."""
    given = {k: getattr(args, k) for k in TIME_ARGS if getattr(args, k, None) is not None}
    if not given:
        return args.model
    try:
        return MODELS.get(args.model or "time").configure(**given)
    except ValueError as exc:
        opts = ", ".join(f"--{TIME_ARGS[k]}" for k in given)
        raise OptionValueError(f"{opts}: {exc} (the time model takes them: --model time)") \
            from None


def _time_args(sp) -> None:
    g = sp.add_argument_group("time model (--model time; implied by any of these)")
    g.add_argument("--speed", type=positive_arg, metavar="M/S", help="flight speed (default 1)")
    g.add_argument("--energy-per-metre", type=positive_arg, metavar="E",
                   help="energy a metre takes, in the unit of --budget (default 1)")
    g.add_argument("--charge-rate", type=positive_arg, metavar="E/S",
                   help="energy a charge puts back per second (default: charging takes no time)")
    g.add_argument("--swap-time", type=float, metavar="SECONDS",
                   help="seconds per charging stop (a battery swap; default 0)")
    g.add_argument("--service-time", type=float, metavar="SECONDS",
                   help="seconds at each service location (hover; default 0)")


def write(obj, path) -> None:
    from .io import save

    if path:
        save(obj, path)
        print(f"wrote {path}")


def write_plot(draw, path) -> None:
    if not path:
        return
    from . import plot

    plot.save(draw(plot), path)
    print(f"wrote {path}")


# --------------------------------------------------------------------------- commands
def common_options(args) -> dict:
    return {k: v for k, v in (("time_limit", args.time_limit), ("seed", args.seed))
            if v is not None}


def stage_options(args, stage: str, method: str) -> dict:
    opts = dict(getattr(args, f"{stage}_option", None) or [])
    if args.verbose and "verbose" not in opts and takes(stage, method, "verbose"):
        opts["verbose"] = True
    return opts


def cmd_demo(args) -> int:
    from .plan import plan

    check_outputs({"--out": args.out, "--plot": args.plot or DEMO_PLOT,
                   "the battery plot": None if args.plot else DEMO_BATTERY_PLOT},
                  plots=("--plot", "the battery plot"))
    inst = Instance.paper(n=200, budget_pct=10, stations_pct=7, seed=0)
    print(describe(inst))
    print(f"\npreset paper ({PRESETS['paper'].description}):")
    p = plan(inst, preset="paper", **common_options(args))
    print_plan(p)
    better = plan(inst, preset="paper", tour="local-search", **common_options(args))
    print(f"with tour=local-search instead: tour {better.tour.cost:.2f} "
          f"({100 * (better.tour.cost / p.tour.cost - 1):+.1f} %), routed "
          f"{better.length:.2f} ({100 * (better.length / p.length - 1):+.1f} %), "
          f"tour stage {better.runtimes['tour']:.3f} s")
    print(f"\npreset {DEFAULT_PRESET} ({PRESETS[DEFAULT_PRESET].description}):")
    flyable = battery_demo(inst, common_options(args))
    write(p, args.out)
    write_plot(lambda plot: plot.plot_plan(p), args.plot or DEMO_PLOT)
    if flyable is not None and args.plot is None:
        write_plot(lambda plot: plot.plot_plan(flyable), DEMO_BATTERY_PLOT)
    return EXIT_OK


def battery_demo(inst, options: dict):
    """The default preset on the demo instance, at a budget where a battery plan exists."""
    from .energy.budget import MinBudgetUnproven, min_budget
    from .plan import plan

    try:
        plan(inst, **options)
    except InfeasibleError as exc:
        print(f"at B = {inst.budget:.4g}: {exc}")
    else:  # pragma: no cover - the demo instance has no battery plan at its B
        pass
    try:
        b_star = min_budget(inst, model="battery")
    except MinBudgetUnproven:
        return None
    print(f"battery model: no plan at B = {inst.budget:.4g} flies (the per-leg plans above "
          f"travel far more than B between charges); the smallest budget with a plan over "
          f"these locations is B* = {b_star:.4g} = {b_star / inst.budget:.2f} B")
    budget = b_star
    for _ in range(6):  # B* admits some plan over those locations; ours may need a little more
        try:
            p = plan(inst.replace(budget=budget), **options)
        except InfeasibleError:
            budget *= 1.05
            continue
        print(f"planned with the {DEFAULT_PRESET} preset at B = {budget:.4g} "
              f"({budget / b_star:.2f} B*), a budget where one exists:")
        print_plan(p)
        return p
    print(f"no plan of the {DEFAULT_PRESET} preset found up to B = {budget:.4g}")
    return None


def cmd_diagnose(args) -> int:
    """Which locations cannot be served, and the smallest budget per model."""
    from .cover import cover as run_cover
    from .energy.budget import budgets, diagnose

    inst = read_instance(args)
    print(describe(inst), flush=True)
    limit = {} if args.time_limit is None else {"time_limit": args.time_limit}
    # the cover gets at most half of the time left, so that B* has the rest
    cover_limit = {} if args.time_limit is None else {
        "time_limit": args.time_limit.child(max(args.time_limit.remaining() / 2, 1e-3))}
    cov = run_cover(inst.pois, inst.radius, method=args.cover, **cover_limit)
    print(f"locations: {cov.summary()}", flush=True)
    worst = EXIT_OK
    # a model with time reads B as the battery model does: its line would repeat that one
    for model in (args.model,) if args.model else [m for m in MODELS if not MODELS[m].timed]:
        bad = diagnose(inst, cov.centres, model)
        b = budgets(inst, cov.centres, model, **limit)  # printed rounded up: plannable
        verdict = "every location can be served on its own" if not bad else \
            f"{len(bad)} location(s) cannot be served"
        print(f"{model} model: {verdict}; smallest budget with a plan B* = {b['fixed']['text']} "
              f"over these locations, {b['free']['text']} over all plans (any locations) "
              f"(B = {inst.budget:.6g})", flush=True)
        for d in bad[:args.show]:
            print(f"  location {d['index']} ({d['x']:.4g}, {d['y']:.4g}): shortest round trip "
                  f"{d['round_trip']:.4g}, {d['excess']:.4g} more than the budget")
        if len(bad) > args.show:
            print(f"  ... and {len(bad) - args.show} more")
        if bad:
            worst = EXIT_INFEASIBLE
    return worst


def cmd_instance(args) -> int:
    check_outputs({"--out": args.out, "--plot": args.plot}, (args.file, args.stations),
                  plots=("--plot",))
    inst = read_instance(args, allow_plan=True)
    print(describe(inst))
    write(inst, args.out)
    write_plot(lambda plot: plot.plot_instance(inst), args.plot)
    return EXIT_OK


def cmd_cover(args) -> int:
    from .cover import cover as run_cover
    from .io import load, read_points_table

    check_outputs({"--out": args.out, "--plot": args.plot}, (args.file,), plots=("--plot",))
    opts = {**common_options(args), **stage_options(args, "cover", args.method)}
    check_method("cover", args.method, opts, "--option", dict(args.cover_option or []))
    check_input(args.file, "input file")
    if is_csv(args.file):
        if args.radius is None:
            raise UsageError(f"{args.file} is a CSV of points: give --radius")
        table = read_points_table(args.file)
        if table.lonlat:
            raise UsageError(f"{args.file} holds longitude/latitude: make an instance of it "
                             f"(projected to metres) with `tourplan instance {args.file} "
                             f"--radius R --budget B --out inst.json` and cover that")
        pts, radius, inst = table.points, args.radius, None
    else:
        inst = _not_a_plan(load(args.file), args.file)
        pts, radius = inst.pois, args.radius if args.radius is not None else inst.radius
    res = run_cover(pts, radius, method=args.method, **opts)
    print(f"{len(pts)} points, radius {radius_text(radius)}: {res.summary()}")
    write(res, args.out)
    if args.plot:
        # a CSV has no stations or budget: draw its points as a stationless instance
        shown = inst.replace(radius=radius) if inst is not None else Instance(
            pois=pts, radius=radius, budget=radius, start=pts[0], name=Path(args.file).name)
        write_plot(lambda plot: plot.plot_instance(shown, res, show_start=inst is not None),
                   args.plot)
    return EXIT_OK


def cmd_plan(args) -> int:
    from .plan import plan
    from .presets import get_preset

    check_outputs({"--out": args.out, "--plot": args.plot}, (args.file, args.stations),
                  plots=("--plot",))
    preset = get_preset(args.preset)
    exact = args.mode == "exact"
    given = model_arg(args)  # --model, with the time model's parameters when given
    model = MODELS.get(given) if given else None
    chosen = {"cover": args.cover or preset.cover,  # exact mode starts from the preset's plan
              "tour": args.tour or preset.tour,
              "energy": args.energy or (model.heuristic if model is not None and not exact else
                                        None if exact else
                                        preset.energy or MODELS.get(preset.model).heuristic)}
    opts = {stage: stage_options(args, stage, name) for stage, name in chosen.items()
            if name is not None}
    for stage, name in chosen.items():
        if name is None:
            continue  # the exact energy method is chosen by plan() from --model
        check_method(stage, name, {**common_options(args), **opts[stage]}, f"--{stage}-option",
                     dict(getattr(args, f"{stage}_option", None) or []))
    inst = read_instance(args)
    print(describe(inst))
    p = plan(inst, cover=args.cover, tour=args.tour, energy=args.energy, preset=preset,
             relocate=args.relocate, mode=args.mode, model=model,
             cover_options=opts["cover"] or None, tour_options=opts["tour"] or None,
             energy_options=opts.get("energy") or None, **common_options(args))
    print_plan(p)
    write(p, args.out)
    write_plot(lambda plot: plot.plot_plan(p), args.plot)
    from .progress import elapsed

    print(f"wall time of the command: {elapsed():.2f} s (reading, planning, checking and "
          f"writing; the table's total is the planning alone)")
    return EXIT_OK


def cmd_check(args) -> int:
    from .io import load

    p = read_plan(args.plan)
    trusted = None
    if args.instance:
        check_input(args.instance, "instance file")
        trusted = _not_a_plan(load(args.instance), args.instance)
    given = model_arg(args)
    sims = simulations(p, trusted, None if given is None else MODELS.get(given))
    print(f"plan: {p!r}")
    if trusted is not None:
        print(f"checked against the instance in {args.instance}")
    print_simulations(p, sims)
    model = MODELS.get(given).name if given else p.model.name
    for m, sim in sims.items():
        for problem in sim.problems:
            print(f"  {m}: {problem}")
    bounds = None
    if args.bounds:
        from .bounds import check_bounds

        bounds = check_bounds(p, whole_plan=True)
    print()
    print(claims_table(p, sims, model, bounds, args.instance))
    ok = sims[model].feasible
    refuted = [b for b in bounds or () if b.verdict == "REFUTED"]
    print(f"verdict: {'feasible' if ok else 'INFEASIBLE'} in the {model} model"
          + ("" if given else " (the plan's own)")
          + (f"; {len(refuted)} bound or optimality claim(s) REFUTED" if refuted else ""))
    return EXIT_OK if ok and not refuted else EXIT_INFEASIBLE


CLAIM_LABELS = {"numbers": "numbers finite", "instance": "instance", "route": "route structure",
                "coverage": "coverage (POIs within r)", "length": "length", "legs": "legs (each)",
                "stages": "stage results agree", "zones": "no-fly zones (no segment enters)"}


def claims_table(p, sims, model: str, bounds, instance_path) -> str:
    """What ``check`` verified and what it only read, one row per claim."""
    from .simulate import CLAIMS

    sim = sims[model]
    rows = []
    for key in CLAIMS:
        if key == "energy":
            for m, s in sims.items():
                own = " (the plan's)" if m == p.model.name else ""
                held = s.verified.get("energy")
                if held is None:
                    verdict = "not checked (a number is not finite)"
                elif m == p.model.name:
                    verdict = "verified" if held else "FAILED"
                else:
                    verdict = f"replayed: {'feasible' if held else 'infeasible'} (not claimed)"
                rows.append((f"energy, {m} model{own}", verdict))
            continue
        held = sim.verified.get(key)
        if held is None:
            verdict = {"instance": "read, not verified (give --instance)",
                       "legs": "not claimed", "stages": "no stage results"}.get(
                key, "not checked (a number is not finite)")
        else:
            verdict = "verified" if held else "FAILED"
            if key == "instance":
                verdict += f" against {instance_path}"
        rows.append((CLAIM_LABELS.get(key, key), verdict))
    checked = {}
    for b in bounds or ():
        checked.setdefault(b.stage, []).append(b)
    for stage, res in p.results.items():
        claim = f"{stage}: status {res.status.value}" + (
            "" if res.bound is None else f", bound {res.bound:.6g}")
        if stage in checked:
            for b in checked[stage]:
                rows.append((f"{stage}: {b.claim}", f"{b.verdict}: {b.reason}"))
        elif bounds is not None:
            rows.append((claim, "nothing to re-derive (no bound, not claimed optimal)"))
        else:
            rows.append((claim, "read, not verified (--bounds re-derives what it can)"))
    header = ("claim", "check")
    widths = [max(len(r[0]) for r in [header, *rows])]
    lines = [f"{header[0].ljust(widths[0])}  {header[1]}",
             f"{'-' * widths[0]}  {'-' * 5}"]
    lines += [f"{c.ljust(widths[0])}  {v}" for c, v in rows]
    return "\n".join(lines)


def cmd_export(args) -> int:
    from .mission import FORMATS, export, format_of

    if args.out != "-":
        check_outputs({"--out": args.out}, (args.plan,))
    try:
        fmt = format_of(args.out, args.format)
    except ValueError as exc:
        raise UsageError(f"{exc}: give --format or an --out ending in "
                         f"{', '.join(f.suffix for f in FORMATS.values())}") from None
    p = read_plan(args.plan)
    try:
        written = export(p, args.out, fmt, per_flight=args.per_flight, altitude=args.altitude,
                         speed=args.speed)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.out != "-":
        names = ", ".join(map(str, written)) if len(written) <= 3 else \
            f"{written[0]} ... {written[-1]}"
        print(f"wrote {names}: {len(p.route)} waypoints ({fmt})")
    return EXIT_OK


# --------------------------------------------------------------------------- the parser
def _solver_args(sp, *stages: str) -> None:
    sp.add_argument("--time-limit", type=time_limit_arg, metavar="SECONDS",
                    help="wall-clock seconds for the whole command (one deadline shared "
                         "by every stage and solver)")
    sp.add_argument("--seed", type=count_arg, help="seed of the randomised methods (>= 0)")
    sp.add_argument("--verbose", "-v", action="store_true",
                    help="show solver progress (exact methods) on stderr")
    for stage in stages:
        flag = "--option" if len(stages) == 1 and stage == "cover" else f"--{stage}-option"
        sp.add_argument(flag, dest=f"{stage}_option", action="append", type=parse_option,
                        metavar="KEY=VALUE",
                        help=f"option of the {stage} method (repeatable), e.g. "
                             + ("kicks=100" if stage == "tour" else "threads=1"))


def _instance_args(sp, *, file_help: str) -> None:
    sp.add_argument("file", nargs="?", help=file_help)
    sp.add_argument("--paper", metavar="SPEC",
                    help="the paper's setup instead of a file, "
                         "e.g. n=200,budget=10,stations=7,seed=0")
    sp.add_argument("--stations", metavar="CSV", help="CSV of charging stations (x, y rows)")
    sp.add_argument("--radius", type=positive_arg, help="sensing radius r")
    sp.add_argument("--budget", type=positive_arg, help="distance B on one charge")
    sp.add_argument("--start", type=parse_point, metavar="X,Y", help="start s (default 0,0)")
    sp.add_argument("--name", help="instance name (default the file's)")
    sp.add_argument("--reserve", type=float, help="fraction of B never used (default 0)")
    sp.add_argument("--depot-charges", action="store_true",
                    help="the start s is a charging station too")
    sp.add_argument("--x-col", metavar="NAME",
                    help="POI CSV column of x (or longitude); default by header: x,y or "
                         "lon,lat / longitude,latitude")
    sp.add_argument("--y-col", metavar="NAME", help="POI CSV column of y (or latitude)")
    sp.add_argument("--id-col", metavar="NAME",
                    help="POI CSV column of the POIs' ids (default the column 'id')")
    sp.add_argument("--radius-col", metavar="NAME",
                    help="POI CSV column of per-POI sensing radii (default the column "
                         "'radius'; --radius overrides it with one radius)")
    sp.add_argument("--crs", metavar="CRS",
                    help="CRS of the CSV coordinates: a projected one (EPSG:32633) keeps x,y "
                         "in it; EPSG:4326 (implied by a lon,lat header) projects to the UTM "
                         "zone of the POIs (or, with a lon,lat header, to this CRS if "
                         "projected); --start is then lon,lat too")
    sp.add_argument("--zones", metavar="FILE",
                    help="no-fly zones: GeoJSON Polygon/MultiPolygon features, KML Polygons "
                         "or WKT (lon/lat for a geographic instance); travel goes around them")
    sp.add_argument("--zone-buffer", type=float, metavar="M",
                    help="margin every zone is grown by (instance units, metres for a "
                         "geographic instance; default 0)")


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(
        prog="tourplan",
        description="Coverage and energy-aware tour planning for a mobile robot.",
        epilog=(f"cover methods: {', '.join(COVER_METHODS.names())}; "
                f"tour methods: {', '.join(TOUR_METHODS.names())}; "
                f"energy methods: {', '.join(ENERGY_METHODS.names())}.  "
                f"Exit status: 0 ok, 1 error, 2 usage, 3 infeasible, 4 no solution in the "
                f"time limit, 130 interrupted."),
    )
    ap.add_argument("--version", action="version", version=f"tourplan {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    demo = sub.add_parser("demo", help="plan the paper's default instance (n=200, B=10%%, C=7%%)")
    demo.add_argument("--out", help="write the plan as JSON")
    demo.add_argument("--plot", help=f"PNG to write (default {DEMO_PLOT})")
    _solver_args(demo)
    demo.set_defaults(func=cmd_demo)

    ins = sub.add_parser("instance", help="build an instance from CSV files (or --paper) and "
                                          "write it as JSON")
    _instance_args(ins, file_help="CSV of POIs (x, y rows), an instance JSON, or a plan JSON "
                                  "(its instance)")
    ins.add_argument("--out", help="write the instance as JSON")
    ins.add_argument("--plot", help="write a PNG of the instance")
    ins.set_defaults(func=cmd_instance)

    cov = sub.add_parser("cover", help="cover the POIs of an instance file or a CSV of points")
    cov.add_argument("file", help="instance JSON, or CSV of x,y rows (needs --radius)")
    cov.add_argument("--radius", type=positive_arg, help="disk radius (default: the instance's)")
    cov.add_argument("--method", default="fastcover+", help="cover method (default fastcover+)")
    cov.add_argument("--out", help="write the cover as JSON")
    cov.add_argument("--plot", help="write a PNG of the points and disks")
    _solver_args(cov, "cover")
    cov.set_defaults(func=cmd_cover)

    pl = sub.add_parser("plan", help="plan a tour: cover, order, route through stations")
    _instance_args(pl, file_help="instance JSON, or CSV of POIs (with --radius and --budget)")
    pl.add_argument("--preset", default=DEFAULT_PRESET, choices=list(PRESETS),
                    help="the stage methods to run (default %(default)s: "
                         f"{PRESETS[DEFAULT_PRESET].description}; paper: "
                         f"{PRESETS['paper'].description}); the options below override it")
    pl.add_argument("--cover", help="cover method (default: the preset's)")
    pl.add_argument("--tour", help="tour method (default: the preset's)")
    pl.add_argument("--energy", help="energy method (default: the heuristic of the preset's "
                                     "model or of --model)")
    pl.add_argument("--relocate", action="store_const", const=True, default=None,
                    help="run the relocation stage (method socp; the default preset does)")
    pl.add_argument("--no-relocate", dest="relocate", action="store_const", const=False,
                    help="no relocation stage")
    pl.add_argument("--mode", choices=("heuristic", "exact"), default="heuristic",
                    help="exact: the preset's plan, then the exact energy TSP of --model "
                         "started from it (the better of the two is kept)")
    pl.add_argument("--model", choices=MODELS.names(),
                    help="energy model (default: the preset's; battery for the default, leg "
                         "for paper)")
    _time_args(pl)
    pl.add_argument("--out", help="write the plan as JSON")
    pl.add_argument("--plot", help="write a PNG of the plan")
    pl.add_argument("--quiet", "-q", action="store_true",
                    help="no progress lines on stderr (written only when it is a terminal)")
    _solver_args(pl, "cover", "tour", "energy")
    pl.set_defaults(func=cmd_plan)

    ch = sub.add_parser("check", help="replay a saved plan under both energy models")
    ch.add_argument("plan", help="plan JSON (from tourplan plan --out)")
    ch.add_argument("--instance", help="instance JSON to check the plan against (trusted)")
    ch.add_argument("--model", choices=MODELS.names(),
                    help="model that decides the exit status (default the plan's own)")
    _time_args(ch)
    ch.add_argument("--bounds", action="store_true",
                    help="re-derive cheap bounds (packing, 1-tree) and a heuristic solution to "
                         "verify or refute the stages' bounds and optimality claims")
    ch.set_defaults(func=cmd_check)

    dg = sub.add_parser("diagnose", help="which locations cannot be served, and the smallest "
                                         "budget with a plan, per energy model")
    _instance_args(dg, file_help="instance JSON, or CSV of POIs (with --radius and --budget)")
    dg.add_argument("--cover", default="fastcover+", help="cover method giving the locations")
    dg.add_argument("--model", choices=MODELS.names(), help="one model (default all)")
    dg.add_argument("--show", type=count_arg, default=10, help="locations to list per model")
    dg.add_argument("--time-limit", type=time_limit_arg, metavar="SECONDS",
                    help="wall-clock seconds for the whole command: the cover gets at most "
                         "half, B* the rest (then reported unproven with its bounds)")
    dg.set_defaults(func=cmd_diagnose)

    ex = sub.add_parser("export", help="write a plan as a mission file: CSV, GeoJSON, KML, "
                                       "QGroundControl .plan or QGC WPL 110 waypoints")
    ex.add_argument("plan", help="plan JSON")
    ex.add_argument("--format", choices=("csv", "geojson", "kml", "qgc", "wpl"),
                    help="default: from --out's suffix (.csv .geojson .kml .plan .waypoints)")
    ex.add_argument("--out", required=True, help="file to write; - for standard output")
    ex.add_argument("--per-flight", action="store_true",
                    help="qgc, wpl: one file per flight, <stem>_flight<k><suffix>")
    ex.add_argument("--altitude", type=float, default=30.0,
                    help="qgc, wpl, kml: flight altitude above home, metres (default 30)")
    ex.add_argument("--speed", type=float, default=None,
                    help="qgc: cruise and hover speed, m/s (default the plan's time model's "
                         "speed, else 5)")
    ex.set_defaults(func=cmd_export)

    try:  # gap and experiment (tourplan.report), where installed
        from .report.commands import add_commands
    except ImportError:
        pass
    else:
        add_commands(sub)
    return ap


# --------------------------------------------------------------------------- entry point
def _error_line(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename:
        return f"{exc.filename}: {exc.strerror or exc}"
    if isinstance(exc, MemoryError):
        return "out of memory (the instance is too large for this method; try a heuristic " \
               "method or a time limit)"
    if isinstance(exc, RecursionError):
        return "input nested too deeply"
    msg = str(exc) or type(exc).__name__
    return " ".join(msg.split())  # one line


def run(argv=None) -> int:
    """Parse ``argv`` and run the command in this process; returns the exit status."""
    try:
        return _run(argv)
    except KeyboardInterrupt:  # at any moment: while parsing, running or reporting
        print(INTERRUPTED_MESSAGE, file=sys.stderr)
        return EXIT_INTERRUPTED


def _run(argv) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors (argparse printed them)
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    from . import progress

    # progress lines on stderr when it is a terminal, never with --quiet; the clock starts now
    progress.configure(enabled=False if getattr(args, "quiet", False) else None)
    try:
        code = args.func(args)
        return EXIT_OK if code is None else code
    except BrokenPipeError:
        quiet_broken_pipe()
        return EXIT_OK
    except InfeasibleError as exc:
        print(f"tourplan: infeasible: {_error_line(exc)}", file=sys.stderr)
        return EXIT_INFEASIBLE
    except NoSolutionError as exc:
        print(f"tourplan: no solution: {_error_line(exc)}", file=sys.stderr)
        return EXIT_NO_SOLUTION
    except OptionValueError as exc:  # a usage error, as argparse words its own
        print(f"tourplan {args.command}: error: {_error_line(exc)} "
              f"(see tourplan {args.command} --help)", file=sys.stderr)
        return EXIT_USAGE
    except (TourplanError, FormatError, ValueError, TypeError, OSError, MemoryError,
            RecursionError, OverflowError) as exc:
        print(f"tourplan: error: {_error_line(exc)}", file=sys.stderr)
        return EXIT_ERROR
    except Exception as exc:  # noqa: BLE001 - a bug, but the user gets one line, not a traceback
        print(f"tourplan: internal error: {type(exc).__name__}: {_error_line(exc)} "
              f"(please report it)", file=sys.stderr)
        return EXIT_ERROR


def main(argv=None) -> int:
    """The ``tourplan`` command.  From the real command line (``argv`` None) the command runs
    under :func:`tourplan.interrupt.supervised`, so Ctrl-C stops any solver at once."""
    if argv is None:
        code = supervised(lambda: run(None))
    else:
        code = run(argv)
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        quiet_broken_pipe()
    return code


if __name__ == "__main__":
    sys.exit(main())
