"""Training metrics to `metrics.jsonl` (one line per update) and TensorBoard (`tb/`)."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np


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


def truncate_metrics(run_dir: Path, update: int) -> None:
    """Drops the records of `run_dir`'s metrics.jsonl past `update`: a resumed run logs again
    the updates that followed its checkpoint (a run stopped between checkpoints)."""
    path = Path(run_dir) / "metrics.jsonl"
    if path.is_file():
        lines = [line for line in path.read_text().splitlines() if line.strip()]
        lines = [line for line, record in zip(lines, _parse_lines(lines, path)) if record["update"] <= update]
        path.write_text("".join(line + "\n" for line in lines))


def _parse_lines(lines: list[str], path: Path) -> list[dict]:
    """The JSON records of `lines`; a last line cut short (a run killed mid-write) is dropped."""
    records = []
    for i, line in enumerate(lines):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError as err:
            if i == len(lines) - 1:
                break
            raise ValueError(f"{path}, line {i + 1}: not a JSON record ({err})") from err
    return records


def metrics_file(run_dir: Path) -> Path | None:
    """`run_dir`'s metrics.jsonl, or its gzipped metrics.jsonl.gz (how results are kept), or None.
    Both at once is refused: a run resumed in a results folder would hide the gzipped history."""
    found = [Path(run_dir) / name for name in ("metrics.jsonl", "metrics.jsonl.gz")
             if (Path(run_dir) / name).is_file()]
    if len(found) == 2:
        raise ValueError(f"{run_dir} holds both metrics.jsonl and metrics.jsonl.gz: gunzip the "
                         "history and append the new lines to it, or move one away")
    return found[0] if found else None


def read_jsonl(path: Path) -> list[dict]:
    """The records of a JSON-lines file, gzipped when its name ends in .gz."""
    path = Path(path)
    text = gzip.decompress(path.read_bytes()).decode() if path.suffix == ".gz" else path.read_text()
    return _parse_lines([line for line in text.splitlines() if line.strip()], path)


def read_metrics(run_dir: Path) -> list[dict]:
    """The records of `run_dir`'s metrics (`metrics_file`), one per update."""
    path = metrics_file(run_dir)
    if path is None:
        raise FileNotFoundError(f"{run_dir} has no metrics.jsonl or metrics.jsonl.gz")
    return read_jsonl(path)
