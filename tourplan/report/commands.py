"""``tourplan gap`` and ``tourplan experiment paper``: thin wrappers over :mod:`tourplan.report`.

``add_commands(subparsers)`` adds both to the main parser (``tourplan.cli``);
``python -m tourplan.report gap ...`` runs them without it.
"""

from __future__ import annotations

import argparse
import sys
import warnings

from ..checks import check_time_limit
from ..errors import TourplanError

__all__ = ["add_commands", "main", "cmd_gap", "cmd_experiment_paper"]


def _ints(text: str) -> list[int]:
    try:
        vals = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}"
                                         ) from None
    if not vals or min(vals) < 1:
        raise argparse.ArgumentTypeError(f"expected integers >= 1, got {text!r}")
    return vals


def _names(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip()]


def _time_limit(text: str) -> float:
    try:
        return check_time_limit(float(text), "--time-limit")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _percent(text: str, *, zero: bool = True) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not ((0 <= x if zero else 0 < x) and x < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number {'>=' if zero else '>'} 0, "
                                         f"got {text!r}")
    return x


def _positive_percent(text: str) -> float:
    return _percent(text, zero=False)


class _Renamed(argparse.Action):
    """An option of ``tourplan plan`` that means something else here: refused, naming the
    option to use (``tourplan plan --budget`` is a distance, ``--stations`` a CSV file; the
    gap families take percentages, ``--budget-pct`` and ``--stations-pct``)."""

    RENAMED = {"--budget": ("--budget-pct", "B in % of the diagonal",
                            "`tourplan plan --budget` is a distance"),
               "--stations": ("--stations-pct", "stations in % of the area",
                              "`tourplan plan --stations` is a CSV file")}

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest=argparse.SUPPRESS, nargs="?",
                         help=argparse.SUPPRESS)

    def __call__(self, parser, namespace, values, option_string=None):
        new, what, plan = self.RENAMED[option_string]
        parser.error(f"{option_string} is {new} in `tourplan gap` ({what}; {plan})")


def cmd_gap(args) -> None:
    from . import render, sweep

    settings = {"family": " ".join(args.family), "n": args.n, "seeds": args.seeds,
                "budget % of diagonal": args.budget_pct,
                "stations % of area": args.stations_pct,
                "stages": args.stages, "time limit per task (s)": args.time_limit,
                "side, radius, start": "50 x 50 square centred at (0, 0), r = 1, s = (0, 0)"}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rows = sweep(args.family, n=args.n, seeds=args.seeds, budget=args.budget_pct,
                     stations=args.stations_pct, stages=args.stages, time_limit=args.time_limit,
                     jobs=args.jobs, out=args.out, backend=args.backend,
                     scheduler=args.scheduler, progress=not args.no_progress)
    for w in caught:
        if w.category is not UserWarning:
            continue  # ResourceWarnings and the like from libraries are not the user's news
        print(f"tourplan gap: {w.message}", file=sys.stderr)
    files = render(rows, args.out, settings)
    print(f"{len(rows)} rows; wrote {', '.join(str(p) for p in files.values())}")


def cmd_experiment_paper(args) -> None:
    from .experiment import paper_experiment

    files = paper_experiment(args.out, quick=args.quick, progress=not args.no_progress)
    print(f"wrote {', '.join(str(p) for p in files.values())}")


def add_commands(subparsers) -> None:
    """Add ``gap`` and ``experiment paper`` to an argparse subparsers object.

    Each sets ``func`` to its handler, which raises :class:`TourplanError` /
    ``ValueError`` for the caller to print as one line.
    """
    gap = subparsers.add_parser(
        "gap", help="gap sweep: each stage's heuristics against its exact model and bounds",
        description="Run every heuristic of each stage beside that stage's exact model and "
                    "lower bounds, and write runs.csv, report.md and report.html to --out.")
    gap.add_argument("--family", nargs="+", default=["paper"], metavar="FAMILY",
                     help="paper, clustered, tsplib, cetsp (or cetsp:DIR), or instance files "
                          "(JSON or .tsp)")
    gap.add_argument("--n", type=_ints, default=[30, 60], help="POI counts, e.g. 30,60,120")
    gap.add_argument("--seeds", type=int, default=3, help="seeds 0..SEEDS-1 (default 3)")
    gap.add_argument("--budget-pct", type=_positive_percent, default=10.0, metavar="PCT",
                     help="B in %% of the diagonal of the generated instances (default 10; "
                          "--paper's budget=)")
    gap.add_argument("--stations-pct", type=_percent, default=7.0, metavar="PCT",
                     help="stations in %% of the area of the generated instances (default 7; "
                          "--paper's stations=)")
    gap.add_argument("--budget", "--stations", action=_Renamed)
    gap.add_argument("--stages", type=_names, default=["cover", "tour", "energy"],
                     help="comma-separated: cover,tour,energy,plan (plan: whole plans of the "
                          "presets and exact mode, over a bound on every plan)")
    gap.add_argument("--time-limit", type=_time_limit, default=20.0, metavar="SECONDS",
                     help="seconds per task, one instance and stage: its heuristics, exact "
                          "model and bounds share them (default 20)")
    gap.add_argument("--jobs", type=int, default=1, help="parallel workers")
    gap.add_argument("--backend", choices=("joblib", "dask"), default="joblib")
    gap.add_argument("--scheduler", help="dask scheduler address (with --backend dask)")
    gap.add_argument("--out", required=True, help="output directory (resumed if it exists)")
    gap.add_argument("--no-progress", action="store_true", help="no progress bar")
    gap.set_defaults(func=cmd_gap)

    exp = subparsers.add_parser("experiment", help="reproduce a paper's experiment")
    exp_sub = exp.add_subparsers(dest="experiment", required=True, metavar="EXPERIMENT")
    paper = exp_sub.add_parser(
        "paper", help="the paper's section V: Figures 4-6 with our methods beside the paper's")
    paper.add_argument("--out", required=True, help="output directory")
    paper.add_argument("--quick", action="store_true", help="a reduced version (under a minute)")
    paper.add_argument("--no-progress", action="store_true", help="no progress bar")
    paper.set_defaults(func=cmd_experiment_paper)


def main(argv=None) -> int:
    """Run ``gap`` or ``experiment paper`` alone (``python -m tourplan.report``)."""
    ap = argparse.ArgumentParser(prog="tourplan")
    add_commands(ap.add_subparsers(dest="command", required=True, metavar="COMMAND"))
    args = ap.parse_args(argv)
    try:
        args.func(args)
    except (TourplanError, ValueError, TypeError, OSError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if isinstance(exc, OSError) and exc.filename:
            msg = f"{exc.filename}: {exc.strerror}"
        print(f"tourplan: error: {msg}", file=sys.stderr)
        return 1
    return 0
