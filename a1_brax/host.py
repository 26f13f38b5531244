"""Where a run ran: this package's version (and git commit, run from a checkout), the versions
of the packages it builds on, the devices and the host CPU, appended to `run_dir/hosts.jsonl`
(one JSON line per start or resume, with the update it started from).

Two runs of one config compute the same numbers bit for bit only on the same install and
host: on a CPU, XLA compiles for the host's instruction set, and the same command's first
update on two CPU hosts differed in the 7th digit (docs/RESULTS.md, "What we learned").
This file says what to compare.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import platform
import subprocess
from pathlib import Path

import jax

import a1_brax
from a1_brax import runfiles

HOSTS_FILE = "hosts.jsonl"
PACKAGES = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "brax", "flax", "optax", "orbax-checkpoint", "numpy")
# The instruction-set extensions that change what XLA's CPU backend emits.
ISA_FLAGS = ("avx", "avx2", "fma", "avx512f", "avx512bw", "avx512dq", "avx512vl", "avx512_vnni",
             "avx512_bf16", "avx512_fp16", "amx_bf16", "amx_tile", "asimd", "sve")


def _version(package: str) -> str | None:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


def _git(root: Path, *args: str) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):  # no git, or it hung
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def source() -> dict:
    """{"version": a1_brax's version}, and where the package runs from a git checkout (an
    editable install) also {"commit": HEAD's hash, "dirty": whether tracked files differ from it}.
    An installed wheel has no checkout: only the version."""
    out = {"version": a1_brax.__version__}
    root = Path(a1_brax.__file__).resolve().parent.parent
    if not (root / ".git").exists():  # not a checkout's root (e.g. site-packages inside some repo)
        return out
    commit = _git(root, "rev-parse", "HEAD")
    if commit:
        out["commit"] = commit
        status = _git(root, "status", "--porcelain", "--untracked-files=no")
        if status is not None:
            out["dirty"] = bool(status)
    return out


def _cpu() -> dict:
    """Model name and ISA flags of the host CPU, from /proc/cpuinfo (empty elsewhere)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {"model": platform.processor() or None, "isa": []}
    fields = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    flags = set((fields.get("flags") or fields.get("Features") or "").split())
    return {"model": fields.get("model name") or fields.get("CPU part"),
            "isa": [f for f in ISA_FLAGS if f in flags]}


def describe() -> dict:
    """Versions, devices and CPU of this process, as a JSON-ready dict."""
    devices = jax.devices()
    return {
        "a1_brax": source(),
        "python": platform.python_version(),
        "packages": {p: _version(p) for p in PACKAGES},
        "devices": {"platform": devices[0].platform, "kind": getattr(devices[0], "device_kind", None),
                    "count": len(devices)},
        "cpu": _cpu() | {"cores": os.cpu_count()},
    }


def record(run_dir: Path, update: int) -> dict:
    """Appends this process's description, stamped with the time and `update`, to hosts.jsonl
    (rewritten atomically: `runfiles.append_line`)."""
    entry = {"update": int(update), "time": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
             **describe()}
    runfiles.append_line(Path(run_dir) / HOSTS_FILE, json.dumps(entry))
    return entry
