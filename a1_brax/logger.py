"""Training metrics to `metrics.jsonl` (one line per update) and TensorBoard (`tb/`)."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np

from a1_brax import runfiles
from a1_brax.cli_errors import UserError


class MetricsLogger:
    def __init__(self, run_dir: Path, steps_per_update: int):
        """`steps_per_update`: env steps an update (worlds x rollout steps), for `env_steps`."""
        self.run_dir = Path(run_dir)
        self.steps_per_update = steps_per_update
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._jsonl = open(self.run_dir / "metrics.jsonl", "a")
        try:
            from tensorboardX import SummaryWriter

            self._tb = SummaryWriter(str(self.run_dir / "tb"))
        except ImportError:  # TensorBoard logging is optional
            self._tb = None

    def log_chunk(self, first_update: int, metrics: dict, wall_time: float, chunk_seconds: float) -> None:
        """Writes one record per update of a chunk; `metrics` values are (n,) arrays."""
        steps_per_update = self.steps_per_update
        n = len(next(iter(metrics.values())))
        for i in range(n):
            update = first_update + i + 1
            record = {k: float(np.asarray(v)[i]) for k, v in metrics.items()}
            record.update(update=update, env_steps=update * steps_per_update,
                          wall_time=round(wall_time, 3), steps_per_second=n * steps_per_update / chunk_seconds)
            self._jsonl.write(json.dumps(record) + "\n")
            if self._tb is not None:
                for key, value in record.items():
                    if key != "update":
                        self._tb.add_scalar(key, value, update)
        self._jsonl.flush()
        if self._tb is not None:
            self._tb.flush()

    def close(self) -> None:
        self._jsonl.close()
        if self._tb is not None:
            self._tb.close()


class MetricsError(UserError, ValueError):
    """A metrics file with a bad line (named), or one that cannot be told apart from another."""


def check_metrics(run_dir: Path) -> None:
    """MetricsError naming the first bad line of `run_dir`'s metrics.jsonl (a line that is not a
    JSON record with an update number, other than a last line cut short); a resume calls it
    before anything runs."""
    path = Path(run_dir) / "metrics.jsonl"
    if path.is_file():
        _numbered_records(path.read_text(), path)


def truncate_metrics(run_dir: Path, update: int) -> int:
    """Drops the records of `run_dir`'s metrics.jsonl past `update`, and a last line cut short:
    a resumed run logs again the updates that followed its checkpoint (a run stopped between
    checkpoints). The file is rewritten atomically (`runfiles.atomic_write`, so a kill during
    the rewrite leaves the old file whole), and only when there is something to drop. Returns
    the number of lines dropped; MetricsError naming a bad line, with the file untouched."""
    path = Path(run_dir) / "metrics.jsonl"
    if not path.is_file():
        return 0
    text = path.read_text()
    lines = [line for line in text.splitlines() if line.strip()]
    kept = [line for _, line, record in _numbered_records(text, path) if record["update"] <= update]
    if len(kept) == len(lines) and (not text or text.endswith("\n")):
        return 0
    runfiles.atomic_write(path, "".join(line + "\n" for line in kept))
    return len(lines) - len(kept)


def _numbered_records(text: str, path: Path) -> list[tuple[int, str, dict]]:
    """`_parse` of a metrics file, whose records must be JSON objects with an integer 'update'."""
    records = _parse(text, path)
    for number, _, record in records:
        if not isinstance(record, dict) or type(record.get("update")) is not int:
            raise MetricsError(f"{path}, line {number}: a JSON value but not a metrics record (no "
                               "integer 'update'); fix or delete that line, then run the command again")
    return records


def _parse(text: str, path: Path) -> list[tuple[int, str, object]]:
    """(line number, line, JSON value) of each non-blank line of `text`; a last line cut short (a
    run killed mid-write) is dropped, a bad line before it is a MetricsError naming it."""
    numbered = [(i + 1, line) for i, line in enumerate(text.splitlines()) if line.strip()]
    records = []
    for k, (number, line) in enumerate(numbered):
        try:
            records.append((number, line, json.loads(line)))
        except json.JSONDecodeError as err:
            if k == len(numbered) - 1:
                break
            raise MetricsError(f"{path}, line {number}: not a JSON record ({err}); fix or delete "
                               "that line, then run the command again") from err
    return records


def metrics_file(run_dir: Path) -> Path | None:
    """`run_dir`'s metrics.jsonl, or its gzipped metrics.jsonl.gz (how results are kept), or None.
    Both at once is refused: a run resumed in a results folder would hide the gzipped history."""
    found = [Path(run_dir) / name for name in ("metrics.jsonl", "metrics.jsonl.gz")
             if (Path(run_dir) / name).is_file()]
    if len(found) == 2:
        raise MetricsError(f"{run_dir} holds both metrics.jsonl and metrics.jsonl.gz: gunzip the "
                         "history and append the new lines to it, or move one away")
    return found[0] if found else None


def read_jsonl(path: Path) -> list[dict]:
    """The records of a JSON-lines file, gzipped when its name ends in .gz."""
    path = Path(path)
    text = gzip.decompress(path.read_bytes()).decode() if path.suffix == ".gz" else path.read_text()
    return [record for _, _, record in _parse(text, path)]


def read_metrics(run_dir: Path) -> list[dict]:
    """The records of `run_dir`'s metrics (`metrics_file`), one per update."""
    path = metrics_file(run_dir)
    if path is None:
        raise FileNotFoundError(f"{run_dir} has no metrics.jsonl or metrics.jsonl.gz")
    return read_jsonl(path)
