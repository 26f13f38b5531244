"""Where the package's data lie: the TOML configs, the robot models and the shipped policies.

The repository's top-level folders `configs/`, `assets/` and `policies/` are the subpackages
`a1_brax.configs`, `a1_brax.assets` and `a1_brax.policies` (pyproject.toml's `package-dir`), so
an editable install reads them in place and a wheel carries them as package data; both are found
through `importlib.resources`. Every other module asks this one for a data file.

Paths a user gives (`--checkpoint`, `--skills`, `train.init_policy`, `distill.teachers`) are
resolved by `policy_path`:
  - a path that exists, or an absolute one, is taken as given (relative to the working directory);
  - a relative `policies` or `policies/<file>` that does not exist under the working directory
    names the shipped policy folder or the shipped `<file>` in it, so the configs' defaults
    (`distill.teachers = ["policies/forward_speed.msgpack", ...]`) and the documented commands
    (`--checkpoint policies/omni.msgpack`) work from any directory, in a checkout or an install;
  - any other path is taken as given (and reported missing by whoever opens it).
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

POLICIES = "policies"  # the first part of a relative path that may name the shipped policies


def _package_dir(name: str) -> Path:
    """The folder of the data subpackage `a1_brax.<name>` on disk.

    MuJoCo reads a model and the meshes it includes from files, so the data must lie on disk (a
    wheel installs unpacked); a zipped install is refused with a clear error. A checkout used
    without installing it (on PYTHONPATH) has no such subpackage: its top-level folder serves."""
    try:
        root = importlib.resources.files(f"a1_brax.{name}")
    except ModuleNotFoundError:
        root = Path(__file__).resolve().parent.parent / name
        if not (root / "__init__.py").is_file():
            raise
    if not isinstance(root, Path):
        raise RuntimeError(f"a1_brax.{name} is not a folder on disk ({root!r}); install the wheel unzipped")
    return root


def config_dir() -> Path:
    """The folder of `base.toml`, `<task>.toml` and `profiles/<profile>.toml`."""
    return _package_dir("configs")


def robots() -> tuple[str, ...]:
    """The robot models shipped under `assets/<robot>/`, e.g. ("a1",)."""
    return tuple(sorted(p.name for p in _package_dir("assets").iterdir() if (p / "scene.xml").is_file()))


def asset_dir(robot: str = "a1") -> Path:
    """The folder of robot `robot`'s MJCF files (`scene.xml` and what it includes), e.g. assets/a1."""
    path = _package_dir("assets") / robot
    if not (path / "scene.xml").is_file():
        raise FileNotFoundError(f"no robot model '{robot}' (assets/{robot}/scene.xml); shipped: {', '.join(robots())}")
    return path


def policy_dir() -> Path:
    """The folder of the shipped policies, `<task>.msgpack` (and `<task>.metrics.jsonl.gz`)."""
    return _package_dir(POLICIES)


def shipped_policy(task: str) -> Path:
    """The shipped policy file of `task` (which may not exist: not every task need ship one)."""
    return policy_dir() / f"{task}.msgpack"


def policy_path(path: str | Path) -> Path:
    """A user's policy path, resolved by the rule in this module's docstring."""
    given = Path(path)
    if given.is_absolute() or given.exists() or not given.parts or given.parts[0] != POLICIES:
        return given
    shipped = policy_dir().joinpath(*given.parts[1:])
    return shipped if shipped.exists() else given


def is_shipped(path: str | Path) -> bool:
    """Whether `path` lies in the shipped policy folder (package data, not a place to write)."""
    return Path(path).resolve().is_relative_to(policy_dir().resolve())


def output_dir(source: str | Path, name: str) -> Path:
    """Default output folder `name` of a command reading `source` (a run dir or a policy file):
    beside it (`<dir>/<name>`), or `./<name>` in the working directory when `source` is shipped."""
    source = Path(source)
    if is_shipped(source):
        return Path(name)
    return (source if source.is_dir() else source.parent) / name
