"""a1_brax/logger.py: metrics written one line per update, truncated on resume, read back plain or gzipped."""

import gzip

import numpy as np
import pytest

from a1_brax.logger import MetricsLogger, metrics_file, read_metrics, truncate_metrics


def write_run(run_dir, updates):
    logger = MetricsLogger(run_dir, steps_per_update=128 * 100)
    logger.log_chunk(0, {"episode/return": np.arange(1, updates + 1, dtype=np.float32) / 2},
                     wall_time=1.0, chunk_seconds=1.0)
    logger.close()


def test_records_truncate_and_gzip(tmp_path):
    write_run(tmp_path / "run", 4)
    records = read_metrics(tmp_path / "run")
    assert [r["update"] for r in records] == [1, 2, 3, 4]
    assert records[2]["env_steps"] == 3 * 128 * 100 and records[2]["episode/return"] == 1.5
    truncate_metrics(tmp_path / "run", 2)
    assert [r["update"] for r in read_metrics(tmp_path / "run")] == [1, 2]
    # a results folder keeps metrics.jsonl gzipped: same records
    (tmp_path / "kept").mkdir()
    plain = (tmp_path / "run" / "metrics.jsonl").read_bytes()
    (tmp_path / "kept" / "metrics.jsonl.gz").write_bytes(gzip.compress(plain))
    assert metrics_file(tmp_path / "kept").name == "metrics.jsonl.gz"
    assert read_metrics(tmp_path / "kept") == read_metrics(tmp_path / "run")


def test_missing_or_doubled_metrics(tmp_path):
    assert metrics_file(tmp_path) is None
    with pytest.raises(FileNotFoundError, match="no metrics.jsonl"):
        read_metrics(tmp_path)
    # a run resumed in a results folder would log to a plain file beside the gzipped history
    write_run(tmp_path, 2)
    (tmp_path / "metrics.jsonl.gz").write_bytes(gzip.compress(b""))
    with pytest.raises(ValueError, match="both metrics.jsonl and metrics.jsonl.gz"):
        read_metrics(tmp_path)


def test_a_last_line_cut_short_is_dropped_and_a_torn_middle_line_named(tmp_path):
    """A run killed while writing leaves half a JSON line at the end: resume and plots go on."""
    write_run(tmp_path, 3)
    path = tmp_path / "metrics.jsonl"
    path.write_text(path.read_text() + '{"update": 4, "episode/ret')
    assert [r["update"] for r in read_metrics(tmp_path)] == [1, 2, 3]
    truncate_metrics(tmp_path, 2)
    assert [r["update"] for r in read_metrics(tmp_path)] == [1, 2]
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], "{torn", lines[1]]) + "\n")
    with pytest.raises(ValueError, match="line 2: not a JSON record"):
        read_metrics(tmp_path)


def test_truncation_rewrites_atomically_and_only_to_drop_lines(tmp_path, monkeypatch):
    from a1_brax import runfiles
    from a1_brax.logger import MetricsError, check_metrics

    write_run(tmp_path, 4)
    path = tmp_path / "metrics.jsonl"
    text, inode = path.read_text(), path.stat().st_ino
    assert truncate_metrics(tmp_path, 4) == 0 and path.stat().st_ino == inode  # untouched
    writes = []
    monkeypatch.setattr(runfiles, "atomic_write", lambda p, data: writes.append((p, data)))
    assert truncate_metrics(tmp_path, 2) == 2
    assert writes == [(path, "".join(line + "\n" for line in text.splitlines()[:2]))]
    assert path.read_text() == text  # the file itself only ever changes by the atomic rename
    monkeypatch.undo()
    path.write_text(text + '{"update": 5, "epi')  # a last line cut short: dropped, though no update is
    assert truncate_metrics(tmp_path, 9) == 1 and path.read_text() == text
    path.write_text(text.replace("\n", "\n\n", 1) + "[1, 2]\n" + text.splitlines()[0] + "\n")
    with pytest.raises(MetricsError, match=r"metrics.jsonl, line 6: a JSON value but not a metrics record"):
        check_metrics(tmp_path)  # line numbers count the blank line
    with pytest.raises(MetricsError, match="line 6"):
        truncate_metrics(tmp_path, 2)


# A resume's truncation in a process of its own, which SIGKILLs itself at the instant the new
# file would replace the old one (the worst moment): a1_brax.logger alone, without the package's
# heavy imports.
KILLED_MID_TRUNCATION = """
import os, signal, sys, types
package = types.ModuleType("a1_brax")
package.__path__ = [sys.argv[2]]
sys.modules["a1_brax"] = package
from a1_brax.logger import truncate_metrics
os.replace = lambda src, dst: os.kill(os.getpid(), signal.SIGKILL)
truncate_metrics(sys.argv[1], 2)
"""


def test_a_kill_during_the_truncation_leaves_the_metrics_whole(tmp_path):
    import os
    import signal
    import subprocess
    import sys

    from a1_brax import logger

    write_run(tmp_path, 4)
    path = tmp_path / "metrics.jsonl"
    text = path.read_text()
    killed = subprocess.run([sys.executable, "-c", KILLED_MID_TRUNCATION, str(tmp_path),
                             os.path.dirname(logger.__file__)], timeout=120)
    assert killed.returncode == -signal.SIGKILL
    assert path.read_text() == text  # every line, not a part of the new file
    left = [p for p in tmp_path.iterdir() if ".tmp" in p.name]  # the write cut short, to delete
    assert len(left) == 1 and left[0].read_text() == "".join(l + "\n" for l in text.splitlines()[:2])
    assert truncate_metrics(tmp_path, 2) == 2  # the next resume's truncation goes through
    assert [r["update"] for r in read_metrics(tmp_path)] == [1, 2]
