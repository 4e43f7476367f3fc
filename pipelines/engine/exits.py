"""The error contract every command of the project keeps (``sweep``, ``train_predictor``,
``report``, ``collect``, ``view``, ``sweeps``):

- bad input: one line naming the argument and what it may be, exit 2, nothing written;
- a fault of the environment (a full disk, a read-only folder, a corrupt file): one line
  naming the file and the cause, exit 3; what was already written stays;
- Ctrl-C: exit 130, SIGTERM: 143 (``pipelines.engine.lifecycle``), without a traceback.

A command's ``main`` raises; ``guarded(main)`` turns what it raises into that line and code.
"""

from __future__ import annotations

import errno
import functools
import os
import sys
from collections.abc import Callable

from pipelines.engine.lifecycle import INTERRUPTED, TERMINATED, Terminated, terminable
from pipelines.engine.store import CorruptFile
from pipelines.engine.text import one_line

# Every exit code of the project's commands (README, "Exit codes"; INTERRUPTED and TERMINATED,
# 130 and 143, are pipelines.engine.lifecycle's: 128 + the signal's number).
COMPLETE = 0  # the work is whole (a sweep: its table holds every point, each ok)
BAD_INPUT = 2  # refused before any work; nothing was written
INCOMPLETE = 3  # a fault of the environment, or some point has no row (each named; a re-run resumes)
HELD = 4  # another live sweep still holds some of the points
FAILED_ROWS = 5  # a sweep's table is whole, but some rows are failed (a re-run gives them again)


class BadArgument(ValueError):
    """A command-line argument that the command refuses: one line, exit 2."""


def fault_line(exc: OSError) -> str:
    """An ``OSError`` as one line naming the file: 'PATH: No space left on device'."""
    names = [n for n in (exc.filename, exc.filename2) if n]
    cause = exc.strerror or (os.strerror(exc.errno) if exc.errno else type(exc).__name__)
    if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
        cause += " (a read-only or protected place: choose another output)"
    elif exc.errno in (errno.ENOSPC, errno.EDQUOT):
        cause += " (free some space; what was written before stays)"
    return f"{' -> '.join(str(n) for n in names)}: {cause}" if names else cause


def counted(n: int, noun: str) -> str:
    """``1 point``, ``3 points``: a count with its noun, singular or plural."""
    return f"{n:,} {noun}{'' if n == 1 else 's'}"


def guarded(main: Callable[..., int | None]) -> Callable[..., None]:
    """``main`` under the contract: its return value (None: 0) or the code of what it raised,
    as the process's exit code (``SystemExit``; a complete run simply returns); a refusal or a
    fault is printed as one ``error:`` line."""

    @functools.wraps(main)
    def run(*args, **kwargs) -> None:

        try:
            with terminable():
                code = main(*args, **kwargs) or COMPLETE
        except KeyboardInterrupt:
            print("interrupted (SIGINT)", file=sys.stderr)
            code = INTERRUPTED
        except Terminated:
            print("interrupted (SIGTERM)", file=sys.stderr)
            code = TERMINATED
        except CorruptFile as exc:
            print(f"error: {one_line(exc)}", file=sys.stderr)
            code = INCOMPLETE
        except OSError as exc:
            print(f"error: {one_line(fault_line(exc))}", file=sys.stderr)
            code = INCOMPLETE
        except MemoryError:
            print("error: out of memory (choose a smaller size)", file=sys.stderr)
            code = INCOMPLETE
        except ValueError as exc:  # BadArgument and every check's refusal
            print(f"error: {one_line(exc)}", file=sys.stderr)
            code = BAD_INPUT
        if code != COMPLETE:
            sys.exit(code)

    return run
