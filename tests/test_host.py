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
