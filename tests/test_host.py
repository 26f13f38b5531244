"""a1_brax/host.py: what a run records of where it ran."""

import importlib.metadata
import json

import jax

from a1_brax import host


def test_describe_names_the_installed_versions_and_devices():
    d = host.describe()
    assert d["packages"]["jax"] == jax.__version__ == importlib.metadata.version("jax")
    assert d["packages"]["mujoco-mjx"] == importlib.metadata.version("mujoco-mjx")
    assert d["devices"]["platform"] == jax.devices()[0].platform and d["devices"]["count"] == len(jax.devices())
    assert set(d["cpu"]["isa"]) <= set(host.ISA_FLAGS)
    json.dumps(d)  # JSON-ready


def test_record_appends_one_line_per_start(tmp_path):
    host.record(tmp_path, 0)
    host.record(tmp_path, 50)
    lines = [json.loads(line) for line in (tmp_path / host.HOSTS_FILE).read_text().splitlines()]
    assert [entry["update"] for entry in lines] == [0, 50]
    assert lines[0]["packages"] == host.describe()["packages"]


def test_the_package_version_and_the_checkout_s_commit_are_recorded(tmp_path, monkeypatch):
    import subprocess
    from pathlib import Path

    import a1_brax

    root = Path(a1_brax.__file__).resolve().parent.parent
    entry = host.record(tmp_path, 0)
    assert entry["a1_brax"]["version"] == a1_brax.__version__
    if (root / ".git").exists():  # the tests run from a checkout (CI's is a clone)
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True).stdout
        assert entry["a1_brax"]["commit"] == head.strip() and isinstance(entry["a1_brax"]["dirty"], bool)
    # Outside a checkout (an installed wheel): the version alone.
    monkeypatch.setattr(a1_brax, "__file__", str(tmp_path / "site-packages" / "a1_brax" / "__init__.py"))
    assert host.source() == {"version": a1_brax.__version__}
