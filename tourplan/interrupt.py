"""Ctrl-C and closed pipes for the command line.

Python runs a SIGINT handler only between bytecodes of the main thread, so a
solver busy in C code (HiGHS, a numba kernel, a KD-tree query over millions
of pairs) sees Ctrl-C only when that call returns: seconds or minutes late.
:func:`supervised` therefore runs the command in a forked child in its own
process group, while the parent only waits: the parent sees Ctrl-C at once,
kills the child's whole group (the child and any solver worker it started),
prints one line and returns :data:`EXIT_INTERRUPTED`.  Where ``fork`` is not
available the command runs in this process (Ctrl-C then stops it when the
solver returns control).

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


def supervised(run: Callable[[], int]) -> int:
    """Run ``run()`` (which returns an exit status) so that Ctrl-C stops it at once.

    Returns the child's exit status, or :data:`EXIT_INTERRUPTED` after SIGINT
    or SIGTERM (the child's process group is killed, one line goes to stderr).
    """
    if not _can_fork():
        return run()
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:  # the child: do the work, never return into the caller's stack
        code = 1
        try:
            os.setpgid(0, 0)
            signal.signal(signal.SIGINT, signal.SIG_DFL)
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
    try:
        os.setpgid(pid, pid)  # also here, so a signal right after fork finds the group
    except OSError:
        pass  # the child already did it, or has already exited

    def stop(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        while True:
            try:
                _, status = os.waitpid(pid, 0)
                break
            except InterruptedError:
                continue
    except KeyboardInterrupt:
        for target in (lambda: os.killpg(pid, signal.SIGKILL),
                       lambda: os.kill(pid, signal.SIGKILL)):
            try:
                target()
                break
            except OSError:
                continue
        try:
            os.waitpid(pid, 0)
        except ChildProcessError:
            pass
        print(INTERRUPTED_MESSAGE, file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, previous)
    code = os.waitstatus_to_exitcode(status)
    # a child killed by a signal (negative code): report it as the shell would
    return code if code >= 0 else 128 - code
