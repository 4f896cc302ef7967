"""The ``tourplan`` console script, which answers Ctrl-C from its first line on.

``import tourplan.cli`` imports the whole library (numpy, scipy, numba, ...):
most of a second, several seconds on a loaded machine, and Ctrl-C there would
end the process with a ``KeyboardInterrupt`` traceback.  This package imports
nothing but :mod:`os` and :mod:`signal`: :func:`main` first makes SIGINT and
SIGTERM print one line and exit with status 130, then imports the command line
and runs it (:func:`tourplan.cli.main`, which hands Ctrl-C on to
:func:`tourplan.interrupt.supervised`).  ``python -m tourplan_launcher`` runs
the same.

It lives outside the ``tourplan`` package because importing any
``tourplan.*`` module first runs ``tourplan/__init__.py``, the slow import
itself.
"""

from __future__ import annotations

import os
import signal

__all__ = ["main"]

EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT), as in :data:`tourplan.interrupt.EXIT_INTERRUPTED`."""

INTERRUPTED_LINE = b"tourplan: interrupted\n"

READY_VARIABLE = "TOURPLAN_STARTUP_LINE"
"""When this environment variable is set, :func:`main` writes ``tourplan: starting`` to
stderr once Ctrl-C is handled (the tests wait for it instead of sleeping)."""


def _interrupted(signum, frame) -> None:  # nothing to clean up yet: nothing has been written
    os.write(2, INTERRUPTED_LINE)
    os._exit(EXIT_INTERRUPTED)


def main() -> int:
    """Handle Ctrl-C, then import and run ``tourplan.cli.main()``; returns its exit status."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(sig) is not signal.SIG_IGN:  # keep `nohup`'s and `&`'s ignore
            signal.signal(sig, _interrupted)
    if os.environ.get(READY_VARIABLE):
        os.write(2, b"tourplan: starting\n")
    from tourplan.cli import main as cli_main

    return cli_main()
