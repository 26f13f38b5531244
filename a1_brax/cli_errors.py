"""One error path for the command-line tools: what failed and what to do, in one line, exit 2.

Every CLI's `main(argv)` is wrapped in `@cli`. A `UserError` (a bad value, a missing, corrupt or
mismatched run, checkpoint or policy file, a run directory in use), a `ConfigError`, an `OSError`
(disk full, permission denied, read-only file system, ...) or a malformed TOML or JSON file ends
the command with one line on stderr,

    error: <what failed>; <what to do>

and exit status 2 (130 for Ctrl-C outside a training loop, whose own handling checkpoints
first), without a traceback. `--debug`, which every CLI's `ArgumentParser` has, prints the
traceback as well and lets the checkpoint libraries log as they like.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import functools
import json
import logging
import re
import sys
import threading
import tomllib
import traceback
from pathlib import Path
from typing import Callable

from a1_brax.schema import ConfigError

# While a command runs: whether it was given --debug (tracebacks and the libraries' logs shown).
DEBUG = False

# The loggers that the checkpoint libraries (orbax, tensorstore, their asyncio loops) write to.
LIBRARY_LOGGERS = ("absl", "orbax", "asyncio", "tensorstore")
MAX_MESSAGE = 1000  # characters of one error line


class UserError(Exception):
    """A failure the user can act on; its message says what failed and what to do."""


class InputError(UserError, ValueError):
    """A bad command-line value (e.g. a waypoint that is not a finite x,y pair)."""


# --- the one error path -------------------------------------------------------------------------
def cli(main: Callable[[list[str]], int]) -> Callable[[list[str] | None], int]:
    """`main(argv) -> exit status` with user-facing failures turned into one `error:` line on
    stderr and exit status 2 (see the module docstring); argv defaults to sys.argv[1:]."""

    @functools.wraps(main)
    def run(argv: list[str] | None = None) -> int:
        global DEBUG
        argv = sys.argv[1:] if argv is None else list(argv)
        outer, DEBUG = DEBUG, "--debug" in argv
        if not DEBUG:
            drop_closed_loop_noise()
        try:
            return main(argv)
        except KeyboardInterrupt:
            _report("interrupted (Ctrl-C); run the command again to start over (a run with a "
                    "checkpoint or a config.json continues with --resume RUN_DIR)")
            return 130
        except user_errors() as err:
            _report(message(err))
            return 2
        finally:
            DEBUG = outer
    return run


def user_errors() -> tuple[type[BaseException], ...]:
    """The exception types that `cli` reports in one line."""
    return UserError, ConfigError, OSError, tomllib.TOMLDecodeError, json.JSONDecodeError


def _report(text: str) -> None:
    if DEBUG:
        traceback.print_exc()
    print(f"error: {text}", file=sys.stderr, flush=True)


def message(err: BaseException) -> str:
    """One line for `err`: its own message, or for an OS error the file, the reason and what to do."""
    if isinstance(err, OSError):
        text = describe_os_error(err)
    elif isinstance(err, tomllib.TOMLDecodeError):
        text = f"a TOML file is malformed ({err}); fix it and run the command again"
    elif isinstance(err, json.JSONDecodeError):
        text = f"a JSON file is malformed ({err}); fix or replace it and run the command again"
    else:
        text = str(err) or type(err).__name__
    return one_line(text)


OS_ERROR_ADVICE = {
    errno.ENOSPC: "free some disk space, then run the command again (a run continues from its "
                  "last checkpoint with --resume RUN_DIR)",
    errno.EDQUOT: "free some of your disk quota, then run the command again (a run continues "
                  "from its last checkpoint with --resume RUN_DIR)",
    errno.EACCES: "check its permissions, or pick a directory you can write to",
    errno.EPERM: "check its permissions, or pick a directory you can write to",
    errno.EROFS: "that file system is read-only: pick a directory on a writable one",
    errno.ENOENT: "check the path",
    errno.ENOTDIR: "a part of the path is a file, not a directory: check the path",
    errno.EISDIR: "that is a directory: give a file",
}


def describe_os_error(err: OSError) -> str:
    """'<file>: <reason>; <what to do>' of an OS error (its own text where it has no errno)."""
    if err.errno is None:
        return str(err)
    where = f"{err.filename}: " if err.filename is not None else ""
    advice = OS_ERROR_ADVICE.get(err.errno, "check the path and the disk, then run the command again")
    return f"{where}{err.strerror or errno.errorcode.get(err.errno, err.errno)}; {advice}"


def one_line(text: str, limit: int = MAX_MESSAGE) -> str:
    """`text` on one line (line breaks and the runs of spaces around them as one space), cut to `limit`."""
    text = re.sub(r"\s*\n\s*", " ", str(text).strip())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def short_reason(err: BaseException, limit: int = 200) -> str:
    """The gist of a library's exception: its first line, without tensorstore's spec dump (an
    OS error's reason, and its file)."""
    if isinstance(err, OSError) and err.strerror:
        return one_line(err.strerror + (f": {err.filename}" if err.filename is not None else ""), limit)
    lines = str(err).strip().splitlines()
    text = re.sub(r"\s*\[tensorstore_spec=.*", "", lines[0]) if lines else type(err).__name__
    return one_line(text, limit)


def disk_full(err: BaseException) -> bool:
    """Whether `err`, or an exception it was raised from, says the disk (or quota) is full."""
    seen = set()
    while err is not None and id(err) not in seen:
        seen.add(id(err))
        if isinstance(err, OSError) and err.errno in (errno.ENOSPC, errno.EDQUOT):
            return True
        if "No space left on device" in str(err) or "Disk quota exceeded" in str(err):
            return True
        err = err.__cause__ or err.__context__
    return False


# --- the libraries' noise -----------------------------------------------------------------------
@contextlib.contextmanager
def quiet_library_logs():
    """The checkpoint libraries' loggers (LIBRARY_LOGGERS) silenced for the block, unless --debug:
    a failed save or restore logs each of its threads' errors, which would bury the one line
    that says what to do (the exception itself still propagates)."""
    if DEBUG:
        yield
        return
    loggers = [logging.getLogger(name) for name in LIBRARY_LOGGERS]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels):
            logger.setLevel(level)


def _closed_loop(value: BaseException | None) -> bool:
    return isinstance(value, RuntimeError) and str(value) == "Event loop is closed"


def drop_closed_loop_noise() -> None:
    """Installs (once, for the process) hooks that drop the `RuntimeError: Event loop is closed`
    tracebacks that tensorstore prints when reads still in flight after orbax gave up on a
    corrupt checkpoint complete on orbax's closed event loop (one per read, possibly after the
    command's own error line). Every other exception is reported as before."""
    if getattr(sys.excepthook, "drops_closed_loop_noise", False):
        return
    excepthook, unraisablehook, thread_hook = sys.excepthook, sys.unraisablehook, threading.excepthook

    def on_exception(kind, value, tb):
        if not _closed_loop(value):
            excepthook(kind, value, tb)

    def on_unraisable(unraisable):
        if not _closed_loop(unraisable.exc_value):
            unraisablehook(unraisable)

    def on_thread_exception(args):
        if not _closed_loop(args.exc_value):
            thread_hook(args)

    on_exception.drops_closed_loop_noise = True
    sys.excepthook, sys.unraisablehook, threading.excepthook = on_exception, on_unraisable, on_thread_exception


# --- arguments ------------------------------------------------------------------------------------
NEGATIVE_VALUE = re.compile(r"-\.?\d")  # "-1,0", "-0.5", "-.5", "-1e-3": a value, not an option


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser with `--debug`, one-line errors (`error: ...; see --help`, exit 2) and
    values that start with a minus sign taken as values: `--waypoints -1,0` is read as
    `--waypoints=-1,0` (argparse alone takes "-1,0" for an unknown option)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.add_argument("--debug", action="store_true",
                          help="on an error, print the traceback and the libraries' logs too")

    def parse_known_args(self, args=None, namespace=None):
        args = sys.argv[1:] if args is None else list(args)
        return super().parse_known_args(self._join_negative_values(args), namespace)

    def _join_negative_values(self, args: list[str]) -> list[str]:
        takes_one = {option for action in self._actions if action.nargs is None
                     for option in action.option_strings}
        out, i = [], 0
        while i < len(args):
            if args[i] == "--":
                return out + args[i:]
            if args[i] in takes_one and i + 1 < len(args) and NEGATIVE_VALUE.match(args[i + 1]):
                out.append(f"{args[i]}={args[i + 1]}")
                i += 2
                continue
            out.append(args[i])
            i += 1
        return out

    def error(self, message: str):
        self.exit(2, f"error: {one_line(message)}; see --help\n")


def path_argument(text: str) -> Path:
    """An argparse `type` for paths: an empty one (`--run-dir ''`, which would mean the current
    directory) is refused."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path; give a directory or file name")
    return Path(text)


def policy_argument(text: str) -> Path:
    """An argparse `type` for a policy file or run directory: `path_argument`, then
    `resources.policy_path` (a relative `policies/...` that is not here names the shipped one)."""
    from a1_brax import resources  # light, but kept out of this module's imports

    return resources.policy_path(path_argument(text))
