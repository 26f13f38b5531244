"""Run files that no fault can leave half-written, and one writer per run directory.

- `atomic_write(path, data)` and `replacing(path)`: the new content goes to a temporary file beside
  `path` (`<name>.<pid>.tmp<suffix>`), is flushed and fsynced, and is renamed over `path`; the
  directory is fsynced after. A reader, or a process killed at any instant (SIGKILL, power loss
  after the rename), sees the old file or the new one, never a part of either. A temporary file
  left beside a run file is a write cut short by SIGKILL and can be deleted.
- `append_line(path, line)`: a JSON-lines file of a few lines (hosts.jsonl) rewritten atomically
  with one more line.
- `RunLock(run_dir)`: the run directory's one-writer lock (`run.lock`).

metrics.jsonl, which grows by a chunk of lines at a time, is appended to (logger.MetricsLogger):
a kill mid-write leaves at most a last line cut short, which readers drop and a resume's
`logger.truncate_metrics` (an `atomic_write`) removes.
"""

from __future__ import annotations

import contextlib
import datetime
import errno
import fcntl
import json
import os
import socket
import sys
from pathlib import Path
from typing import Iterator

from a1_brax.cli_errors import UserError

LOCK_FILE = "run.lock"


@contextlib.contextmanager
def replacing(path: Path) -> Iterator[Path]:
    """A temporary path beside `path`, with its suffix (so that writers that pick a format by it,
    matplotlib and imageio, still do), to write the new file to; when the block ends without an
    exception it is fsynced and renamed over `path`, else removed. The parent is created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    fsync_directory(path.parent)


def atomic_write(path: Path, data: bytes | str) -> None:
    """Writes `data` (str: UTF-8) to `path` atomically (`replacing`)."""
    with replacing(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)


def fsync_directory(path: Path) -> None:
    """Makes a rename in directory `path` durable; a no-op where directories cannot be fsynced."""
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def append_line(path: Path, line: str) -> None:
    """`path` (a small JSON-lines file) rewritten atomically with `line` added; a last line cut
    short (no newline at its end) is dropped first."""
    path = Path(path)
    text = path.read_text() if path.is_file() else ""
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    atomic_write(path, text + line.rstrip("\n") + "\n")


def save_figure(fig, path: Path, **kwargs) -> Path:
    """`fig.savefig(path, **kwargs)`, atomically (`replacing`)."""
    with replacing(path) as tmp:
        fig.savefig(tmp, **kwargs)
    return Path(path)


def ensure_writable_dir(path: Path, flag: str) -> Path:
    """`path`, created if missing, after checking that a file can be written in it: a command
    fails here, before its work, not when it writes the results. UserError naming `flag`."""
    path = Path(path)
    probe = path / f".write-test.{os.getpid()}.tmp"
    try:
        path.mkdir(parents=True, exist_ok=True)
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))
        os.unlink(probe)
    except OSError as err:
        reason = err.strerror or str(err)
        raise UserError(f"cannot write to {path} ({reason}): give {flag} a directory you can write to") from err
    return path


class RunLocked(UserError):
    """Another process holds the run directory's lock."""


class RunLock:
    """The one-writer lock of a run directory: an exclusive `fcntl.flock` on RUN_DIR/run.lock,
    held while a trainer (train, batch, distill) writes the run, and the holder's process id,
    host, command and start time written into the file. A second trainer on the same directory
    gets `RunLocked` naming the holder. The kernel releases a flock when its process ends,
    however it ends (SIGKILL included), so the file a dead process leaves behind is taken over
    by the next trainer without a word. Where the file system has no flock (some network file
    systems), a warning says so and the run goes on unlocked.

        with RunLock(run_dir):
            ...  # write the run
    """

    def __init__(self, run_dir: Path):
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_FILE
        self._fd: int | None = None

    def __enter__(self) -> RunLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def acquire(self) -> None:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            if err.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                os.close(fd)
                print(f"warning: cannot lock {self.run_dir} ({err.strerror}): make sure that no "
                      "other trainer writes to it at the same time", file=sys.stderr, flush=True)
                return
            holder = _read_holder(fd)
            os.close(fd)
            raise RunLocked(f"{self.run_dir} is in use by {describe_holder(holder)}: one trainer at a "
                            "time writes a run; wait for it to end (or stop it), then run the command again") from None
        holder = {"pid": os.getpid(), "host": socket.gethostname(), "command": " ".join(sys.argv),
                  "since": datetime.datetime.now().isoformat(timespec="seconds")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(holder) + "\n").encode(), 0)
        self._fd = fd

    def release(self) -> None:
        """Empties the lock file (nobody holds it) and releases the lock; the file stays (removing
        it would let a trainer waiting on the old file and one on a new file both hold a lock)."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            os.ftruncate(fd, 0)
        except OSError:
            pass
        finally:
            os.close(fd)  # closing releases the flock


def _read_holder(fd: int) -> dict:
    try:
        holder = json.loads(os.pread(fd, 4096, 0).decode())
    except (OSError, ValueError):
        return {}
    return holder if isinstance(holder, dict) else {}


def describe_holder(holder: dict) -> str:
    """'process 123 on host h (python -m a1_brax.train ..., since 2025-...)', or what is known."""
    if not holder.get("pid"):
        return "another process"
    text = f"process {holder['pid']}"
    if holder.get("host"):
        text += f" on {holder['host']}"
    details = [d for d in (holder.get("command"), f"since {holder['since']}" if holder.get("since") else None) if d]
    return text + (f" ({', '.join(details)})" if details else "")
