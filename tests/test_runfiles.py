"""a1_brax/runfiles.py: atomic writes that a fault leaves whole, and the one-writer lock of a run."""

import errno
import json
import os
import signal
import socket
import subprocess
import sys

import pytest

from a1_brax import runfiles
from a1_brax.cli_errors import UserError


def _no_temp_files(directory):
    return not [p.name for p in directory.iterdir() if ".tmp" in p.name]


def test_atomic_write_replaces_the_whole_file_or_nothing(tmp_path, monkeypatch):
    path = tmp_path / "policy.msgpack"
    runfiles.atomic_write(path, b"old")
    runfiles.atomic_write(path, "new")
    assert path.read_bytes() == b"new" and _no_temp_files(tmp_path)

    def disk_full(fd):  # a full disk shows at the flush to it
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(os, "fsync", disk_full)
    with pytest.raises(OSError, match="No space left"):
        runfiles.atomic_write(path, b"newer")
    assert path.read_bytes() == b"new" and _no_temp_files(tmp_path)
    monkeypatch.undo()

    def killed(src, dst):  # a process killed before its rename: the old file stays
        raise KeyboardInterrupt
    monkeypatch.setattr(os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        runfiles.atomic_write(path, b"newer")
    assert path.read_bytes() == b"new"


def test_replacing_keeps_the_suffix_for_format_sniffing_writers(tmp_path):
    out = tmp_path / "sub" / "curves.png"
    with runfiles.replacing(out) as tmp:
        assert tmp.parent == out.parent and tmp.suffix == ".png" and tmp != out
        tmp.write_bytes(b"png")
    assert out.read_bytes() == b"png" and _no_temp_files(out.parent)
    with pytest.raises(RuntimeError):
        with runfiles.replacing(out) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("the writer failed")
    assert out.read_bytes() == b"png" and _no_temp_files(out.parent)


def test_append_line_drops_a_torn_last_line(tmp_path):
    path = tmp_path / "hosts.jsonl"
    runfiles.append_line(path, '{"update": 0}')
    path.write_text(path.read_text() + '{"update": 4, "pack')  # a last line cut short (a copy or a disk fault)
    runfiles.append_line(path, '{"update": 4}\n')
    assert path.read_text() == '{"update": 0}\n{"update": 4}\n'


def test_a_second_writer_is_refused_naming_the_holder(tmp_path):
    run = tmp_path / "run"
    with runfiles.RunLock(run):
        holder = json.loads((run / runfiles.LOCK_FILE).read_text())
        assert holder["pid"] == os.getpid() and holder["host"] == socket.gethostname()
        # flock conflicts between open files, so a second lock in this same process is refused too
        with pytest.raises(runfiles.RunLocked, match=f"{run} is in use by process {os.getpid()} on "
                                                     f"{socket.gethostname()}") as caught:
            runfiles.RunLock(run).acquire()
        assert isinstance(caught.value, UserError) and "\n" not in str(caught.value)
    assert (run / runfiles.LOCK_FILE).read_text() == ""  # released: nobody holds it
    with runfiles.RunLock(run):
        pass


# Another process taking a run's lock: runfiles alone, without the package's heavy imports.
HOLDER = """
import sys, time, types
package = types.ModuleType("a1_brax")
package.__path__ = [sys.argv[2]]
sys.modules["a1_brax"] = package
from a1_brax.runfiles import RunLock
RunLock(sys.argv[1]).acquire()
print("locked", flush=True)
time.sleep(600)
"""


def test_a_live_holder_is_named_and_a_killed_ones_lock_is_taken_over(tmp_path):
    """Another process holds the lock: refused, naming it. SIGKILLed, it leaves its lock file
    (with its pid) behind, which the next writer takes over."""
    run = tmp_path / "run"
    child = subprocess.Popen([sys.executable, "-c", HOLDER, str(run), os.path.dirname(runfiles.__file__)],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "locked"
        with pytest.raises(runfiles.RunLocked, match=f"in use by process {child.pid} on {socket.gethostname()}"):
            runfiles.RunLock(run).acquire()
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=60)
        child.stdout.close()
    assert json.loads((run / runfiles.LOCK_FILE).read_text())["pid"] == child.pid  # stale, left behind
    with runfiles.RunLock(run):
        assert json.loads((run / runfiles.LOCK_FILE).read_text())["pid"] == os.getpid()


def test_an_unwritable_directory_is_named_before_any_work(tmp_path, monkeypatch):
    out = tmp_path / "results"
    real_open = os.open

    def read_only(path, flags, *args, **kwargs):
        if str(path).startswith(str(out)) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            raise OSError(errno.EROFS, "Read-only file system", str(path))
        return real_open(path, flags, *args, **kwargs)
    monkeypatch.setattr(os, "open", read_only)
    with pytest.raises(UserError, match=r"cannot write to .*results \(Read-only file system\): give --out a "
                                        "directory you can write to"):
        runfiles.ensure_writable_dir(out, "--out")
    monkeypatch.undo()
    assert runfiles.ensure_writable_dir(out, "--out") == out and list(out.iterdir()) == []
