"""Gap-analysis reports and the paper's experiment.

>>> from tourplan import report
>>> rows = report.sweep("paper", n=[30], seeds=2, stages=("cover", "tour"), time_limit=5,
...                     progress=False)                                    # doctest: +SKIP
>>> report.render(rows, "gap-report", settings={"family": "paper"})        # doctest: +SKIP

(The doctests skip these two: they solve exact models, about 5 s, and write ``gap-report/``.)

:func:`sweep` runs every heuristic of each stage beside the stage's exact
model and lower bounds and returns one :class:`Row` per run;
:func:`render` writes ``runs.csv``, ``report.md`` and a self-contained
``report.html``; :func:`paper_experiment` reproduces the paper's Figures 4-6.
``tourplan.report.commands.add_commands`` adds ``gap`` and ``experiment
paper`` to the command line.
"""

from .families import FAMILIES, clustered, instances, tsplib
from .sweeps import FIELDS, STAGES, Row, read_rows, sweep, write_rows

__all__ = ["sweep", "render", "Row", "read_rows", "write_rows", "FIELDS", "STAGES", "FAMILIES",
           "clustered", "tsplib", "instances", "paper_experiment"]


def render(rows, out_dir, settings=None):
    """Write ``runs.csv``, ``report.md``, ``report.html`` and the plots (see :mod:`.rendering`)."""
    from .rendering import render as _render

    return _render(rows, out_dir, settings)


def paper_experiment(out_dir, *, quick: bool = False, progress: bool = True, **kwargs):
    """Reproduce the paper's Figures 4-6 (see :mod:`.experiment`)."""
    from .experiment import paper_experiment as _run

    return _run(out_dir, quick=quick, progress=progress, **kwargs)
