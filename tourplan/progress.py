"""Progress lines on stderr for the long steps of a run (core: imports nothing of tourplan).

A large site takes seconds to minutes per stage; :func:`step` says what starts and
how long it took, on standard error, so a user sees the command working and where
the time goes::

    tourplan: [   0.0 s] cover: fastcover+ on 100000 POIs ...
    tourplan: [   1.2 s] cover: fastcover+ on 100000 POIs: done in 1.2 s

Lines are written only when standard error is a terminal (so pipes, logs and
tests stay clean) unless :func:`configure` says otherwise: the CLI's ``--quiet``
turns them off, ``configure(enabled=True)`` on (with any ``stream``).  The clock
in brackets is the time since :func:`configure` (the CLI calls it first) or since
the first line.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

__all__ = ["configure", "enabled", "note", "step", "elapsed"]

_state: dict = {"enabled": None, "stream": None, "t0": None}


def configure(enabled: bool | None = None, stream: TextIO | None = None) -> None:
    """Set whether progress lines are written (None: when the stream is a terminal) and
    where (default ``sys.stderr`` at the time of writing); restarts the clock."""
    if enabled is not None and not isinstance(enabled, bool):
        raise TypeError(f"enabled must be True, False or None, got {enabled!r}")
    _state.update(enabled=enabled, stream=stream, t0=time.perf_counter())


def _stream() -> TextIO:
    return _state["stream"] if _state["stream"] is not None else sys.stderr


def enabled() -> bool:
    """Whether :func:`note` and :func:`step` write (see :func:`configure`)."""
    if _state["enabled"] is not None:
        return _state["enabled"]
    try:
        return bool(_stream().isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def elapsed() -> float:
    """Seconds since :func:`configure` (or the first progress line)."""
    if _state["t0"] is None:
        _state["t0"] = time.perf_counter()
    return time.perf_counter() - _state["t0"]


def note(message: str) -> None:
    """Write one progress line (when :func:`enabled`)."""
    if not enabled():
        return
    t = elapsed()
    try:
        stream = _stream()
        stream.write(f"tourplan: [{t:6.1f} s] {message}\n")
        stream.flush()
    except (OSError, ValueError):  # a closed or broken stderr never stops the work
        pass


@contextmanager
def step(what: str) -> Iterator[None]:
    """``with step("cover: fastcover+ on 10^6 POIs"):`` writes a line as the step starts and
    one with its duration as it ends (or ``failed after`` when it raises)."""
    if not enabled():
        yield
        return
    note(f"{what} ...")
    t0 = time.perf_counter()
    try:
        yield
    except BaseException:
        note(f"{what}: failed after {time.perf_counter() - t0:.1f} s")
        raise
    note(f"{what}: done in {time.perf_counter() - t0:.1f} s")
