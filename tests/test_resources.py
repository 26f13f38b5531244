"""a1_brax/resources.py: the package data is found, and user policy paths resolve by its rule.
(The built wheel is checked by .ci/wheel_check.sh, not here.)"""

import importlib.metadata
import importlib.resources
from pathlib import Path

import pytest

import a1_brax
from a1_brax import config, resources

REPO = Path(__file__).resolve().parents[1]


def test_the_data_subpackages_are_the_top_level_folders():
    # The tests run on the editable install: the package data is the repository's folders.
    assert resources.config_dir() == REPO / "configs" == config.CONFIG_DIR
    assert resources.asset_dir("a1") == REPO / "assets" / "a1"
    assert resources.policy_dir() == REPO / "policies"
    assert (resources.config_dir() / "base.toml").is_file()
    assert (resources.asset_dir() / "scene.xml").is_file()
    assert "a1" in resources.robots()


def test_every_task_ships_its_config_and_policy():
    for task in config.available_tasks():
        assert (resources.config_dir() / f"{task}.toml").is_file()
        assert resources.shipped_policy(task) == REPO / "policies" / f"{task}.msgpack"
        assert resources.shipped_policy(task).is_file()


def test_an_unknown_robot_is_named_with_the_shipped_ones():
    with pytest.raises(FileNotFoundError, match="no robot model 'nope'.*shipped: .*a1"):
        resources.asset_dir("nope")


def test_policy_paths_fall_back_to_the_shipped_policies_only_for_policies_paths(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shipped = resources.policy_dir()
    assert resources.policy_path("policies/forward.msgpack") == shipped / "forward.msgpack"
    assert resources.policy_path(Path("policies")) == shipped
    assert resources.policy_path("policies/missing.msgpack") == Path("policies/missing.msgpack")
    assert resources.policy_path("runs/forward-1") == Path("runs/forward-1")  # stays relative to the CWD
    assert resources.policy_path("forward.msgpack") == Path("forward.msgpack")
    # A path that exists under the working directory wins over the shipped one.
    (tmp_path / "policies").mkdir()
    (tmp_path / "policies" / "forward.msgpack").write_bytes(b"mine")
    assert resources.policy_path("policies/forward.msgpack") == Path("policies/forward.msgpack")
    assert resources.policy_path("policies") == Path("policies")
    assert resources.policy_path(tmp_path / "x.msgpack") == tmp_path / "x.msgpack"  # absolute: as given


def test_outputs_of_a_shipped_policy_go_to_the_working_directory(tmp_path):
    assert resources.is_shipped(resources.shipped_policy("forward")) and resources.is_shipped(resources.policy_dir())
    assert resources.output_dir(resources.shipped_policy("forward"), "eval") == Path("eval")
    assert resources.output_dir(resources.policy_dir(), "navigate") == Path("navigate")
    run = tmp_path / "run"
    run.mkdir()
    assert not resources.is_shipped(run)
    assert resources.output_dir(run, "eval") == run / "eval"
    assert resources.output_dir(run / "policy.msgpack", "eval") == run / "eval"


def test_a_checkout_on_the_path_without_an_install_reads_its_folders(monkeypatch):
    def not_installed(package):
        raise ModuleNotFoundError(f"No module named '{package}'")

    monkeypatch.setattr(importlib.resources, "files", not_installed)
    assert resources.config_dir() == REPO / "configs"
    assert resources.policy_dir() == REPO / "policies"
    with pytest.raises(ModuleNotFoundError):
        resources._package_dir("nothing")


@pytest.mark.parametrize("module", ["train", "eval", "demo", "export", "navigate", "batch", "distill", "plots"])
def test_every_cli_prints_the_version(module, capsys):
    cli = importlib.import_module(f"a1_brax.{module}")
    with pytest.raises(SystemExit) as exit_:
        cli.main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"a1_brax {a1_brax.__version__}"


def test_the_installed_metadata_takes_its_version_from_the_package():
    # pyproject.toml's version is dynamic, read from a1_brax.__version__ (reinstall after a bump).
    assert importlib.metadata.version("a1_brax") == a1_brax.__version__


def test_the_default_teachers_resolve_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    teachers = config.load_config("omni").distill.teachers
    assert teachers and all(t.startswith("policies/") for t in teachers)
    assert [resources.policy_path(t) for t in teachers] == [resources.policy_dir() / Path(t).name for t in teachers]
    assert all(resources.policy_path(t).is_file() for t in teachers)
