"""experiments/cross_model.sh: one native evaluation per paper task and robot, the turns scored
with the paper's capped term, rows already written skipped, and one table of them all. The
evaluations are replaced by a stand-in `python` that records its arguments and writes a row."""

import os
import subprocess
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "cross_model.sh"
TASKS = ("forward", "backward", "turn_cw", "turn_ccw", "forward_speed")
HEADER = "| task | robot | steps |\n|---|---|---|\n"

FAKE_PYTHON = """#!/usr/bin/env bash
echo "$@" >> "$CALLS"
while [ $# -gt 0 ]; do
  case $1 in --task) task=$2;; --robot) robot=$2;; --out) out=$2;; esac; shift
done
mkdir -p "$out"
printf '| task | robot | steps |\\n|---|---|---|\\n| %s | %s | 3500 |\\n' "$task" "$robot" > "$out/$task.md"
echo '{}' > "$out/$task.json"
"""


def run_script(tmp_path: Path, *args: str, robots: str | None = None) -> list[str]:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    fake = bin_dir / "python"
    fake.write_text(FAKE_PYTHON)
    fake.chmod(0o755)
    calls = tmp_path / "calls.txt"
    calls.write_text("")
    env = dict(os.environ, PATH=f"{bin_dir}:{os.environ['PATH']}", CALLS=str(calls))
    if robots is not None:
        env["ROBOTS"] = robots
    subprocess.run(["bash", str(SCRIPT), *args], cwd=tmp_path, env=env, check=True,
                   capture_output=True, text=True)
    return calls.read_text().splitlines()


def test_every_task_on_both_robots_then_one_table(tmp_path):
    policies = tmp_path / "policies"
    policies.mkdir()
    for task in TASKS:
        (policies / f"{task}.msgpack").write_bytes(b"")
    calls = run_script(tmp_path, str(policies), str(tmp_path / "out"), "7")
    assert len(calls) == 10
    for call in calls:
        args = call.split()
        task = args[args.index("--task") + 1]
        assert args[args.index("--checkpoint") + 1] == str(policies / f"{task}.msgpack")
        assert args[args.index("--engine") + 1] == "mujoco"
        assert args[args.index("--episodes") + 1] == "7"
        capped = "task.velocity_shape=capped" in args
        assert capped == task.startswith("turn_")
    robots = sorted(c.split()[c.split().index("--robot") + 1] for c in calls)
    assert robots == ["a1"] * 5 + ["menagerie_a1"] * 5
    table = (tmp_path / "out" / "table.md").read_text()
    assert table.startswith(HEADER)
    assert table.count("| task |") == 1
    assert len(table.splitlines()) == 2 + 10

    # A second run writes nothing new and keeps the table.
    assert run_script(tmp_path, str(policies), str(tmp_path / "out")) == []
    assert (tmp_path / "out" / "table.md").read_text() == table


def test_one_robot_and_run_directories(tmp_path):
    runs = tmp_path / "runs"
    for task in TASKS:
        (runs / f"{task}-robust-s0").mkdir(parents=True)
        (runs / f"{task}-robust-s0" / "policy.msgpack").write_bytes(b"")
    calls = run_script(tmp_path, str(runs), str(tmp_path / "out"), robots="menagerie_a1")
    assert len(calls) == 5
    assert all("--robot menagerie_a1" in c for c in calls)
    assert any(str(runs / "turn_cw-robust-s0" / "policy.msgpack") in c for c in calls)
