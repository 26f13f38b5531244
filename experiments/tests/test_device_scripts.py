"""experiments/device/keep_batch.sh, unpack_batch.sh and adopt_local_batch.sh: a batch kept in the tree
comes back byte for byte and follows every unpack, whether a GPU call or a CPU run trained it."""

import gzip
import json
import shutil
import subprocess
import tarfile
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "device" / "keep_batch.sh"


def keep_batch(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(SCRIPT), *args], cwd=cwd, capture_output=True, text=True)


def files_of(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def unfinished_batch(tmp_path: Path) -> Path:
    """runs/device/b (two lanes' history) and runs/carry/b (their latest checkpoints), as
    unpack_batch.sh leaves them."""
    lanes = [{"name": f"forward-s{seed}", "task": "forward", "seed": seed} for seed in (0, 1)]
    for root in ("runs/device/b", "runs/carry/b"):
        (tmp_path / root).mkdir(parents=True)
        (tmp_path / root / "lanes.json").write_text(json.dumps(lanes))
    for lane in lanes:
        config = json.dumps({"train": {"num_updates": 10}})
        history = tmp_path / "runs/device/b" / lane["name"]
        history.mkdir()
        (history / "config.json").write_text(config)
        (history / "metrics.jsonl").write_text(
            "".join(json.dumps({"update": u, "seed": lane["seed"]}) + "\n" for u in range(1, 5)))
        checkpoint = tmp_path / "runs/carry/b" / lane["name"] / "checkpoints" / "4"
        checkpoint.mkdir(parents=True)
        (checkpoint.parent.parent / "config.json").write_text(config)
        (checkpoint / "state").write_bytes(bytes(range(256)) * (lane["seed"] + 1))
    return tmp_path


def test_save_then_restore_in_a_new_checkout_gives_back_the_batch(unfinished_batch: Path):
    repo = unfinished_batch
    before = files_of(repo / "runs")
    saved = keep_batch(repo, "save", "b", "experiments/results/x/b")
    assert saved.returncode == 0, saved.stdout + saved.stderr
    assert (repo / "experiments/carry/b.tar.gz").is_file()
    kept = repo / "experiments/results/x/b/forward-s1/metrics.jsonl.gz"
    assert gzip.decompress(kept.read_bytes()) == (repo / "runs/device/b/forward-s1/metrics.jsonl").read_bytes()

    shutil.rmtree(repo / "runs")  # what a fresh checkout looks like
    restored = keep_batch(repo, "restore", "b", "experiments/results/x/b")
    assert restored.returncode == 0, restored.stdout + restored.stderr
    assert files_of(repo / "runs") == before


def test_restore_refuses_to_overwrite_a_carry(unfinished_batch: Path):
    repo = unfinished_batch
    assert keep_batch(repo, "save", "b", "out/b").returncode == 0
    again = keep_batch(repo, "restore", "b", "out/b")
    assert again.returncode != 0 and "exists" in again.stdout


def test_a_finished_batch_keeps_its_metrics_and_no_tarball(unfinished_batch: Path):
    repo = unfinished_batch
    assert keep_batch(repo, "save", "b", "out/b").returncode == 0
    shutil.rmtree(repo / "runs/carry")  # unpack_batch.sh removes the carry of a finished batch
    finished = keep_batch(repo, "save", "b", "out/b")
    assert finished.returncode == 0 and "finished" in finished.stdout
    assert not (repo / "experiments/carry/b.tar.gz").exists()
    assert (repo / "out/b/forward-s0/metrics.jsonl.gz").is_file()


def test_an_unknown_mode_is_named():
    wrong = keep_batch(SCRIPT.parent, "keep", "b", "out")
    assert wrong.returncode != 0 and "not keep" in wrong.stdout


def test_carry_refreshes_the_tarball_reproducibly_and_removes_it_when_finished(unfinished_batch: Path):
    repo = unfinished_batch
    tarball = repo / "experiments/carry/b.tar.gz"
    assert keep_batch(repo, "carry", "b").returncode == 0
    first = tarball.read_bytes()
    (repo / "runs/carry/b/forward-s0/checkpoints/4/state").touch()  # a new mtime, the same bytes
    assert keep_batch(repo, "carry", "b").returncode == 0
    assert tarball.read_bytes() == first  # no new blob in git for an unchanged checkpoint
    shutil.rmtree(repo / "runs/carry")
    finished = keep_batch(repo, "carry", "b")
    assert finished.returncode == 0 and "git rm" in finished.stdout and not tarball.exists()


def test_save_and_restore_need_a_folder(unfinished_batch: Path):
    missing = keep_batch(unfinished_batch, "save", "b")
    assert missing.returncode != 0 and "needs DIR" in missing.stdout


def test_unpack_merges_the_history_and_refreshes_a_kept_tarball(unfinished_batch: Path):
    """What a call brings back (updates 5-6, checkpoint 6) lands in the history, the carry and the tarball."""
    repo = unfinished_batch
    assert keep_batch(repo, "carry", "b").returncode == 0
    incoming = repo / "incoming"
    for seed in (0, 1):
        lane = incoming / f"forward-s{seed}"
        (lane / "checkpoints" / "6").mkdir(parents=True)
        (lane / "checkpoints" / "6" / "state").write_bytes(b"six")
        (lane / "config.json").write_text(json.dumps({"train": {"num_updates": 10}}))
        (lane / "metrics.jsonl").write_text("".join(json.dumps({"update": u}) + "\n" for u in (5, 6)))
    (incoming / "lanes.json").write_text((repo / "runs/carry/b/lanes.json").read_text())
    files_at = repo / "files"
    files_at.mkdir()
    with tarfile.open(files_at / "b.tar.gz.part00", "w:gz") as packed:
        for path in sorted(incoming.rglob("*")):
            packed.add(path, arcname=str(path.relative_to(incoming)), recursive=False)
    script = SCRIPT.parent / "unpack_batch.sh"
    unpacked = subprocess.run(["bash", str(script), str(files_at), "b"], cwd=repo, capture_output=True, text=True)
    assert unpacked.returncode == 0, unpacked.stdout + unpacked.stderr
    history = (repo / "runs/device/b/forward-s0/metrics.jsonl").read_text().splitlines()
    assert [json.loads(line)["update"] for line in history] == [1, 2, 3, 4, 5, 6]
    with tarfile.open(repo / "experiments/carry/b.tar.gz") as kept:
        names = kept.getnames()
    assert "b/forward-s1/checkpoints/6/state" in names and not any("checkpoints/4" in n for n in names)


def adopt(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    script = SCRIPT.parent / "adopt_local_batch.sh"
    return subprocess.run(["bash", str(script), *args], cwd=cwd, capture_output=True, text=True)


def test_a_batch_run_here_is_adopted_as_a_device_return(unfinished_batch: Path):
    """A CPU resume of batch b (updates 5-6 in its own run dir, checkpoints 5 and 6, one snapshot)
    merges into the history; the carry and the kept tarball move to its latest checkpoint."""
    repo = unfinished_batch
    assert keep_batch(repo, "carry", "b").returncode == 0
    local = repo / "runs/local/b"
    local.mkdir(parents=True)
    (local / "lanes.json").write_text((repo / "runs/carry/b/lanes.json").read_text())
    for seed in (0, 1):
        lane = local / f"forward-s{seed}"
        for update in (5, 6):
            (lane / "checkpoints" / str(update)).mkdir(parents=True)
            (lane / "checkpoints" / str(update) / "state").write_bytes(b"state %d" % update)
        (lane / "policies").mkdir()
        (lane / "policies" / "000006.msgpack").write_bytes(b"snapshot")
        (lane / "policy.msgpack").write_bytes(b"latest")
        (lane / "config.json").write_text(json.dumps({"train": {"num_updates": 10}}))
        (lane / "metrics.jsonl").write_text("".join(json.dumps({"update": u}) + "\n" for u in (5, 6)))
    adopted = adopt(repo, "runs/local/b", "b")
    assert adopted.returncode == 0, adopted.stdout + adopted.stderr
    history = repo / "runs/device/b/forward-s1"
    assert [json.loads(line)["update"] for line in (history / "metrics.jsonl").read_text().splitlines()] == list(range(1, 7))
    assert (history / "policies/000006.msgpack").read_bytes() == b"snapshot"
    assert sorted(p.name for p in (repo / "runs/carry/b/forward-s0/checkpoints").iterdir()) == ["6"]
    with tarfile.open(repo / "experiments/carry/b.tar.gz") as kept:
        names = kept.getnames()
    assert "b/forward-s0/checkpoints/6/state" in names and not any("checkpoints/5" in n for n in names)


def test_adopt_names_a_folder_that_is_not_a_batch(tmp_path: Path):
    (tmp_path / "run").mkdir()
    refused = adopt(tmp_path, "run", "b")
    assert refused.returncode != 0 and "no lanes.json" in refused.stdout


def test_slim_tree_leaves_the_results_out_and_brings_them_back(tmp_path: Path):
    """`on`: experiments/results/ is not in the working tree (so a call does not send it) and
    nothing is staged for deletion; `size` counts only what is there; `off`: back byte for byte."""
    script = SCRIPT.parent / "slim_tree.sh"
    git = lambda *args: subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args],
                                       cwd=tmp_path, capture_output=True, text=True, check=True).stdout
    git("init", "-q")
    (tmp_path / "a1_brax").mkdir()
    (tmp_path / "a1_brax/env.py").write_bytes(b"x" * 1000)
    (tmp_path / "experiments/results/h100").mkdir(parents=True)
    (tmp_path / "experiments/results/h100/metrics.jsonl.gz").write_bytes(bytes(range(256)) * 40)
    git("add", "-A")
    git("commit", "-qm", "init")
    before = files_of(tmp_path / "experiments")
    slim = lambda *args: subprocess.run(["bash", str(script), *args], cwd=tmp_path, capture_output=True, text=True)

    assert slim("on").returncode == 0
    assert not (tmp_path / "experiments/results").exists()
    assert git("status", "--porcelain") == ""
    (tmp_path / "carried").mkdir()
    (tmp_path / "carried/w.whl").write_bytes(b"w" * 500)
    size = slim("size", "carried")
    assert size.returncode == 0 and size.stdout.startswith("1500 bytes"), size.stdout + size.stderr
    assert slim("off").returncode == 0
    assert files_of(tmp_path / "experiments") == before
    bad = slim("shrink")
    assert bad.returncode == 2 and "on|off|size" in bad.stderr


def test_pack_sends_the_checkpoint_of_unfinished_lanes_and_the_new_snapshots(tmp_path: Path):
    """What paper_batch.sh brings back: the finished lane without its checkpoint, snapshots
    after each lane's SINCE (or none with SNAPSHOTS=0), a lane without a checkpoint left out."""
    run = tmp_path / "runs/carry/b"
    lanes = {"done": 10, "going": 6}  # lane -> its latest checkpoint; num_updates is 10
    for name, latest in lanes.items():
        lane = run / name
        (lane / "checkpoints" / str(latest)).mkdir(parents=True)
        (lane / "checkpoints" / str(latest) / "state").write_bytes(b"s")
        (lane / "policies").mkdir()
        for update in (2, 4, 6):
            (lane / "policies" / f"{update:06d}.msgpack").write_bytes(b"p")
        for file in ("config.json", "metrics.jsonl", "policy.msgpack"):
            (lane / file).write_text(json.dumps({"train": {"num_updates": 10}}))
    (run / "empty").mkdir()
    (run / "lanes.json").write_text("[]")
    script = SCRIPT.parent / "pack_batch.sh"

    def packed(*args: str, **env: str) -> list[str]:
        out = subprocess.run(["bash", str(script), str(run), *args], cwd=tmp_path, capture_output=True,
                             env={"PATH": "/usr/bin:/bin", **env})
        assert out.returncode == 0, out.stderr.decode()
        assert b"empty: no checkpoint, left out" in out.stderr
        (tmp_path / "b.tar.gz").write_bytes(out.stdout)
        with tarfile.open(tmp_path / "b.tar.gz") as tar:
            return sorted(n for n in tar.getnames() if n.endswith(("state", ".msgpack", ".json")))

    assert packed("going=2") == [
        "done/config.json", "done/policies/000002.msgpack", "done/policies/000004.msgpack",
        "done/policies/000006.msgpack", "done/policy.msgpack", "going/checkpoints/6/state", "going/config.json",
        "going/policies/000004.msgpack", "going/policies/000006.msgpack", "going/policy.msgpack", "lanes.json"]
    assert packed(SNAPSHOTS="0", SINCE="4") == [
        "done/config.json", "done/policy.msgpack", "going/checkpoints/6/state", "going/config.json",
        "going/policy.msgpack", "lanes.json"]
    assert "going/policies/000006.msgpack" in packed(SINCE="4") and "going/policies/000004.msgpack" not in packed(SINCE="4")


def test_pack_runs_names_files_without_plus_and_keeps_snapshots_apart(tmp_path: Path):
    """Packed for a transfer that refuses a file name with "+" and a file over 16 MiB."""
    run = tmp_path / "runs/device/turn_cw+n800-fast"
    for name in ("config.json", "metrics.jsonl", "train.log", "policy.msgpack", "checkpoints/800/state",
                 "tb/events", "policies/000050.msgpack", "policies/000100.msgpack", "policies/000800.msgpack"):
        (run / name).parent.mkdir(parents=True, exist_ok=True)
        (run / name).write_text(name)
    (tmp_path / "out").mkdir()
    (tmp_path / "out2").mkdir()
    script = SCRIPT.parent / "pack_runs.sh"
    packed = subprocess.run(["bash", str(script), "fast", "turn_cw+n800"], cwd=tmp_path, capture_output=True,
                            text=True, env={"OUT": "out", "PATH": "/usr/bin:/bin"})
    assert packed.returncode == 0, packed.stdout + packed.stderr
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "turn_cw_n800-fast-policies.tar.gz", "turn_cw_n800-fast.tar.gz"]
    with tarfile.open(tmp_path / "out/turn_cw_n800-fast.tar.gz") as tar:
        files = {m.name for m in tar.getmembers() if m.isfile()}
    assert files == {f"turn_cw+n800-fast/{n}" for n in ("config.json", "metrics.jsonl", "train.log", "policy.msgpack")}
    with tarfile.open(tmp_path / "out/turn_cw_n800-fast-policies.tar.gz") as tar:
        assert sorted(tar.getnames()) == ["turn_cw+n800-fast/policies/000100.msgpack",
                                          "turn_cw+n800-fast/policies/000800.msgpack"]
    together = subprocess.run(["bash", str(script), "fast", "turn_cw+n800"], cwd=tmp_path, capture_output=True,
                              text=True, env={"OUT": "out2", "PATH": "/usr/bin:/bin", "SNAPSHOTS_APART": "0"})
    assert together.returncode == 0, together.stdout + together.stderr
    assert [p.name for p in (tmp_path / "out2").iterdir()] == ["turn_cw_n800-fast.tar.gz"]
    with tarfile.open(tmp_path / "out2/turn_cw_n800-fast.tar.gz") as tar:
        files = {m.name for m in tar.getmembers() if m.isfile()}
    assert {f"turn_cw+n800-fast/policies/{n}.msgpack" for n in ("000050", "000100", "000800")} <= files
    assert not any("checkpoints" in f or "/tb/" in f for f in files)
