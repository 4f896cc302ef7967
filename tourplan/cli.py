"""The ``tourplan`` command line.

Every command prints a short human summary; ``--out`` writes JSON and
``--plot`` a PNG.  Errors print one line and exit with status 1 (2 for bad
arguments), never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import __version__
from .cover import COVER_METHODS
from .cover import cover as run_cover
from .energy import ENERGY_METHODS
from .errors import TourplanError
from .instance import Instance
from .io import load, read_points_csv, save
from .plan import DEFAULT_ENERGY, PAPER_TOUR, Plan, plan
from .simulate import simulate
from .tour import TOUR_METHODS

PAPER_KEYS = {"n": int, "budget": float, "stations": float, "seed": int}
DEMO_PLOT = "tourplan-demo.png"


def parse_paper(spec: str) -> Instance:
    """``"n=200,budget=10,stations=7,seed=0"`` -> ``Instance.paper(...)`` (any subset of keys)."""
    values = {}
    for part in filter(None, (p.strip() for p in spec.split(","))):
        key, eq, val = part.partition("=")
        key = key.strip()
        if not eq or key not in PAPER_KEYS:
            raise ValueError(f"--paper: expected key=value with keys {', '.join(PAPER_KEYS)}, "
                             f"got {part!r}")
        try:
            values[key] = PAPER_KEYS[key](val)
        except ValueError:
            raise ValueError(f"--paper: {key} must be {PAPER_KEYS[key].__name__}, "
                             f"got {val!r}") from None
    return Instance.paper(n=values.get("n", 200), budget_pct=values.get("budget", 10.0),
                          stations_pct=values.get("stations", 7.0), seed=values.get("seed", 0))


def read_instance(args) -> Instance:
    if getattr(args, "paper", None) is not None:
        if args.file:
            raise ValueError("give either an instance file or --paper, not both")
        return parse_paper(args.paper)
    if not args.file:
        raise ValueError("give an instance file (JSON) or --paper n=...,budget=...,stations=...")
    obj = load(args.file)
    if isinstance(obj, Plan):
        return obj.instance
    return obj


def table(rows, header) -> str:
    rows = [tuple(map(str, r)) for r in rows]
    widths = [max(len(x) for x in col) for col in zip(header, *rows, strict=True)]
    line = lambda r: "  ".join(x.ljust(w) for x, w in zip(r, widths, strict=True))  # noqa: E731
    return "\n".join([line(header), line(["-" * w for w in widths]), *map(line, rows)])


def describe(inst: Instance) -> str:
    lo, hi = inst.pois.min(axis=0), inst.pois.max(axis=0)
    return (f"instance: {inst.name or '(unnamed)'}\n"
            f"  {inst.n} POIs in [{lo[0]:.3g}, {hi[0]:.3g}] x [{lo[1]:.3g}, {hi[1]:.3g}], "
            f"radius r = {inst.radius:g}\n"
            f"  {inst.k} charging stations, budget B = {inst.budget:.4g}, "
            f"start s = ({inst.start[0]:g}, {inst.start[1]:g})")


def print_plan(p: Plan) -> None:
    print(p.summary())
    for model in ("leg", "battery"):
        sim = simulate(p, model)
        ratio = sim.max_between_charges / p.instance.budget
        print(f"simulation, {model} model: {'feasible' if sim.feasible else 'INFEASIBLE'}"
              f" (longest segment {sim.max_segment:.3f}, most travelled between charges "
              f"{sim.max_between_charges:.2f} = {ratio:.2f} B)")


def write_plot(p: Plan, path) -> None:
    from . import plot

    plot.save(plot.plot_plan(p), path)
    print(f"wrote {path}")


def cmd_demo(args) -> None:
    inst = Instance.paper(n=200, budget_pct=10, stations_pct=7, seed=0)
    print(describe(inst))
    p = plan(inst)
    print_plan(p)
    better = plan(inst, tour="local-search")
    print(f"with tour=local-search instead: tour {better.tour.cost:.2f} "
          f"({100 * (better.tour.cost / p.tour.cost - 1):+.1f} %), routed "
          f"{better.length:.2f} ({100 * (better.length / p.length - 1):+.1f} %), "
          f"tour stage {better.runtimes['tour']:.3f} s")
    if args.out:
        save(p, args.out)
        print(f"wrote {args.out}")
    write_plot(p, args.plot or DEMO_PLOT)


def cmd_cover(args) -> None:
    path = Path(args.file)
    if path.suffix.lower() == ".csv":
        if args.radius is None:
            raise ValueError("--radius is required for a CSV file of points")
        pts, radius = read_points_csv(path), args.radius
        inst = None
    else:
        inst = load(path)
        inst = inst.instance if isinstance(inst, Plan) else inst
        pts, radius = inst.pois, args.radius if args.radius is not None else inst.radius
    res = run_cover(pts, radius, method=args.method)
    print(f"{len(pts)} points, radius {radius:g}: {res.summary()}")
    if args.out:
        save(res, args.out)
        print(f"wrote {args.out}")
    if args.plot:
        from . import plot

        # a CSV has no stations or budget: draw its points as a stationless instance
        shown = inst.replace(radius=radius) if inst is not None else Instance(
            pois=pts, radius=radius, budget=1.0, start=pts[0], name=path.name)
        plot.save(plot.plot_instance(shown, res, show_start=inst is not None), args.plot)
        print(f"wrote {args.plot}")


def cmd_plan(args) -> None:
    inst = read_instance(args)
    print(describe(inst))
    p = plan(inst, cover=args.cover, tour=args.tour, energy=args.energy)
    print_plan(p)
    if args.out:
        save(p, args.out)
        print(f"wrote {args.out}")
    if args.plot:
        write_plot(p, args.plot)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="tourplan",
        description="Coverage and energy-aware tour planning for a mobile robot.",
        epilog=(f"cover methods: {', '.join(COVER_METHODS.names())}; "
                f"tour methods: {', '.join(TOUR_METHODS.names())}; "
                f"energy methods: {', '.join(ENERGY_METHODS.names())}"),
    )
    ap.add_argument("--version", action="version", version=f"tourplan {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    demo = sub.add_parser("demo", help="plan the paper's default instance (n=200, B=10%%, C=7%%)")
    demo.add_argument("--out", help="write the plan as JSON")
    demo.add_argument("--plot", help=f"PNG to write (default {DEMO_PLOT})")
    demo.set_defaults(func=cmd_demo)

    cov = sub.add_parser("cover", help="cover the POIs of an instance file or a CSV of points")
    cov.add_argument("file", help="instance JSON, or CSV of x,y rows (needs --radius)")
    cov.add_argument("--radius", type=float, help="disk radius (default: the instance's)")
    cov.add_argument("--method", default="fastcover+", help="cover method (default fastcover+)")
    cov.add_argument("--out", help="write the cover as JSON")
    cov.add_argument("--plot", help="write a PNG of the points and disks")
    cov.set_defaults(func=cmd_cover)

    pl = sub.add_parser("plan", help="plan a tour: cover, order, route through stations")
    pl.add_argument("file", nargs="?", help="instance JSON")
    pl.add_argument("--paper", metavar="SPEC",
                    help="the paper's setup instead of a file, "
                         "e.g. n=200,budget=10,stations=7,seed=0")
    pl.add_argument("--cover", default="fastcover+", help="cover method (default fastcover+)")
    pl.add_argument("--tour", default=PAPER_TOUR,
                    help=f"tour method (default {PAPER_TOUR}, the paper's; try local-search)")
    pl.add_argument("--energy", default=DEFAULT_ENERGY,
                    help=f"energy method (default {DEFAULT_ENERGY})")
    pl.add_argument("--out", help="write the plan as JSON")
    pl.add_argument("--plot", help="write a PNG of the plan")
    pl.set_defaults(func=cmd_plan)

    from .report.commands import add_commands

    add_commands(sub)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except (TourplanError, ValueError, TypeError, OSError) as exc:
        msg = str(exc) or type(exc).__name__
        if isinstance(exc, OSError) and exc.filename:
            msg = f"{exc.filename}: {exc.strerror}"
        print(f"tourplan: error: {msg}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
