"""Ctrl-C and closed pipes for the command line.

Python runs a SIGINT handler only between bytecodes of the main thread, so a
solver busy in C code (HiGHS, a numba kernel, a KD-tree query over millions
of pairs) sees Ctrl-C only when that call returns: seconds or minutes late.
:func:`supervised` therefore runs the command in a forked child in its own
process group, while the parent only waits: the parent sees Ctrl-C at once,
kills the child's whole group (the child and any solver worker it started),
prints one line and exits with :data:`EXIT_INTERRUPTED`.  Where ``fork`` is not
available the command runs in this process (Ctrl-C then stops it when the
solver returns control).

The handling starts where this module's :func:`supervised` is called; the
``tourplan`` console script (:mod:`tourplan_launcher`) handles Ctrl-C during
the imports before it, so that there is no moment at which Ctrl-C gives a
traceback.

A closed pipe (``tourplan demo | head -1``) ends the command quietly:
:func:`quiet_broken_pipe` points standard output at ``/dev/null`` so that
neither the rest of the command nor the interpreter's final flush reports it.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable

__all__ = ["supervised", "quiet_broken_pipe", "EXIT_INTERRUPTED"]

EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT), as shells report it."""

INTERRUPTED_MESSAGE = "tourplan: interrupted"


def quiet_broken_pipe() -> None:
    """After a BrokenPipeError on stdout: send the rest of the output nowhere."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def _can_fork() -> bool:
    if not hasattr(os, "fork") or not hasattr(os, "killpg"):
        return False
    try:  # under a test harness stdout is often not fd 1: run in-process there
        return sys.stdout.fileno() == 1 and sys.stderr.fileno() == 2
    except (AttributeError, ValueError, OSError):
        return False


class _Supervisor:
    """What a Ctrl-C must do, by phase: ``"forking"`` defers it until the child's pid is
    known; ``"running"`` kills the child's group; before and after, it ends the process."""

    def __init__(self) -> None:
        self.pid = os.getpid()  # the supervising process (a forked child sees another pid)
        self.phase = "before"
        self.child: int | None = None
        self.pending = False

    def on_signal(self, signum, frame) -> None:
        if os.getpid() != self.pid:  # the child, before it resets its handlers: the parent
            os._exit(EXIT_INTERRUPTED)  # prints the line
        if self.phase == "forking" and self.child is None:
            self.pending = True  # acted on as soon as fork() has returned the pid
            return
        self.stop()

    def stop(self) -> None:
        """Kill the child's group (if running), reap it, print one line, exit 130."""
        if self.child is not None and self.phase != "done":
            for kill in (os.killpg, os.kill):
                try:
                    kill(self.child, signal.SIGKILL)
                    break
                except OSError:
                    continue
            try:
                os.waitpid(self.child, 0)
            except ChildProcessError:
                pass
        try:
            os.write(2, INTERRUPTED_MESSAGE.encode() + b"\n")
        except OSError:
            pass
        os._exit(EXIT_INTERRUPTED)


def supervised(run: Callable[[], int]) -> int:
    """Run ``run()`` (which returns an exit status) so that Ctrl-C stops it at once.

    Returns the child's exit status; after SIGINT or SIGTERM at any moment of
    the call the child's process group is killed, one line goes to stderr and
    the process exits with :data:`EXIT_INTERRUPTED` (``os._exit``: this is
    meant for a command line's entry point, which has nothing left to do).

    The handler is installed before the fork and never leaves a gap: a signal
    while forking is deferred until the child's pid is known, and the child is
    reaped only after the parent stops treating its pid as live (a zombie's pid
    is never reused), so no other process can be killed by mistake.
    """
    if not _can_fork():
        try:  # in this process: run() answers KeyboardInterrupt with one line
            if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
                signal.signal(signal.SIGINT, signal.default_int_handler)
            return run()
        except KeyboardInterrupt:
            print(INTERRUPTED_MESSAGE, file=sys.stderr)
            return EXIT_INTERRUPTED
    sup = _Supervisor()
    for sig in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, sup.on_signal)
    sys.stdout.flush()
    sys.stderr.flush()
    sup.phase = "forking"
    pid = os.fork()
    if pid == 0:  # the child: do the work, never return into the caller's stack
        code = 1
        try:
            os.setpgid(0, 0)
            signal.signal(signal.SIGINT, signal.SIG_DFL)
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            code = run()
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        except BaseException as exc:  # noqa: BLE001 - one line, never a traceback
            print(f"tourplan: error: {type(exc).__name__}: {exc}", file=sys.stderr)
            code = 1
        finally:
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except (BrokenPipeError, OSError, ValueError):
                    pass
            os._exit(code if isinstance(code, int) else 1)
    sup.child = pid
    sup.phase = "running"
    if sup.pending:
        sup.stop()
    try:
        os.setpgid(pid, pid)  # also here, so a signal right after fork finds the group
    except OSError:
        pass  # the child already did it, or has already exited
    if hasattr(os, "waitid"):  # wait without reaping (the pid stays the child's), stop
        os.waitid(os.P_PID, pid, os.WEXITED | os.WNOWAIT)  # killing it, then reap
    sup.phase = "done"
    _, status = os.waitpid(pid, 0)
    code = os.waitstatus_to_exitcode(status)
    # a child killed by a signal (negative code): report it as the shell would
    return code if code >= 0 else 128 - code
