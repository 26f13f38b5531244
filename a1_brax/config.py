"""The configuration, loaded from `configs/*.toml` and overrides and validated on load.

`load_config(task, overrides, profile)` merges `configs/base.toml`, `configs/<task>.toml`, an
optional `configs/profiles/<profile>.toml` and `overrides` (dotted keys, e.g.
`{"env.num_worlds": 4096}` or the CLI's `--set env.num_worlds=4096`). Any unknown key, wrong type
or value outside its allowed set raises `ConfigError` naming the key and what is allowed.
The schema (the dataclasses, the allowed values, the checks) is schema.py's; its names are
importable from here too.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
import typing
from pathlib import Path
from typing import Any, Mapping

from a1_brax import resources
from a1_brax.schema import (  # noqa: F401  (the schema's names, as importable from here)
    ALLOWED, NON_NEGATIVE, PAPER_TASKS, POSITIVE, ROBOTS, TASKS, UNIT_INTERVAL, CommandRangesConfig, Config,
    ConfigError, CurriculumConfig, DistillConfig, EnvConfig, ObsNoiseConfig, ObsScaleConfig, PPOConfig,
    RandomizationConfig, RewardConfig, TaskConfig, TrainConfig, check, check_minibatches, value)

CONFIG_DIR = resources.config_dir()


def available_tasks() -> tuple[str, ...]:
    return TASKS


def available_profiles() -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in (CONFIG_DIR / "profiles").glob("*.toml")))


def _read_toml(path: Path) -> dict[str, Any]:
    with open(path, "rb") as f:
        try:
            return tomllib.load(f)
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"{path} is not valid TOML ({err}); fix that line") from err


def _merge(base: dict[str, Any], over: Mapping[str, Any], where: str) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if key not in base:
            raise ConfigError(f"unknown config key '{where}{key}' (allowed: {', '.join(sorted(base))})")
        if isinstance(base[key], dict):
            if not isinstance(value, Mapping):
                raise ConfigError(f"config key '{where}{key}' is a section, got {value!r}")
            out[key] = _merge(base[key], value, f"{where}{key}.")
        else:
            out[key] = value
    return out


def _parse_value(text: str) -> Any:
    """Parses a CLI value as a TOML value (`4096`, `0.5`, `true`, `[1, 2]`), else a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _nest(overrides: Mapping[str, Any]) -> dict[str, Any]:
    nested: dict[str, Any] = {}
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        node = nested
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = _parse_value(value) if isinstance(value, str) else value
    return nested


def _coerce(value: Any, hint: Any, key: str) -> Any:
    origin = typing.get_origin(hint)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config key '{key}' must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config key '{key}' must be an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key '{key}' must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"config key '{key}' must be a finite number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key '{key}' must be a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"config key '{key}' must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], key) for v in value)
        if len(value) != len(args):
            raise ConfigError(f"config key '{key}' must have {len(args)} entries, got {value!r}")
        return tuple(_coerce(v, a, key) for v, a in zip(value, args))
    raise TypeError(f"unsupported config type {hint}")


def _build(cls: type, data: Mapping[str, Any], where: str) -> Any:
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for field in dataclasses.fields(cls):
        key = f"{where}{field.name}"
        if field.name not in data:
            raise ConfigError(f"config key '{key}' is missing")
        hint = hints[field.name]
        if dataclasses.is_dataclass(hint):
            kwargs[field.name] = _build(hint, data[field.name], f"{key}.")
        else:
            kwargs[field.name] = _coerce(data[field.name], hint, key)
    return cls(**kwargs)


def _profile_layers(profile: str, seen: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    """`configs/profiles/<profile>.toml` and the profiles it extends (`extends = "<name>"`),
    the furthest first: each layer goes over the one before."""
    if profile not in available_profiles():
        raise ConfigError(f"unknown profile '{profile}'; valid profiles: {', '.join(available_profiles())}")
    if profile in seen:
        raise ConfigError(f"profile '{profile}' extends itself: {' -> '.join(seen + (profile,))}")
    data = _read_toml(CONFIG_DIR / "profiles" / f"{profile}.toml")
    parent = data.pop("extends", None)
    return ([] if parent is None else _profile_layers(parent, seen + (profile,))) + [data]


def load_config(
    task: str = "forward",
    overrides: Mapping[str, Any] | None = None,
    profile: str | None = None,
) -> Config:
    """Loads and validates the config of `task` (one of `TASKS`).

    Args:
      task: task name, e.g. "turn_cw".
      overrides: dotted keys to values, applied last, e.g. {"env.num_worlds": 4096}.
      profile: optional `configs/profiles/<profile>.toml` (over the profile it `extends`, if any),
        applied before the overrides.
    """
    if task not in TASKS:
        raise ConfigError(f"unknown task '{task}'; valid tasks: {', '.join(TASKS)}")
    data = _read_toml(CONFIG_DIR / "base.toml")
    data = _merge(data, _read_toml(CONFIG_DIR / f"{task}.toml"), "")
    for layer in _profile_layers(profile) if profile is not None else []:
        data = _merge(data, layer, "")
    data = _merge(data, _nest(overrides or {}), "")
    cfg = _build(Config, data, "")
    check(cfg)
    return cfg


def as_scored(cfg: Config) -> Config:
    """`cfg` with what evaluation holds equal for every policy, whatever it was trained with:
    the paper's randomisation and pushes (`configs/base.toml`'s [randomization], nothing of the
    robust profile's), the default fall rule (`env.fall_on_knee_contact`) and the default MJX
    implementation (`env.impl`: the evaluating machine's, not the training machine's)."""
    base = load_config("forward")
    env = dataclasses.replace(cfg.env, fall_on_knee_contact=base.env.fall_on_knee_contact, impl=base.env.impl)
    return dataclasses.replace(cfg, env=env, randomization=base.randomization)


# Keys of removed options, each with the value it had in every config (saved configs, the
# shipped policies' among them, still hold them): read past, or refused with another value.
RETIRED = {"task": {"tracking_kernel": "linear", "tracking_combine": "mean", "tracking_sigma_sq": None},
           "env": {"previous_joints": "targets"}}


def _without_retired(data: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(data)
    for section, keys in RETIRED.items():
        if not isinstance(out.get(section), Mapping):
            continue
        out[section] = dict(out[section])
        for key, only in keys.items():
            saved = out[section].pop(key, only)
            if only is not None and saved != only:
                raise ConfigError(f"config key '{section}.{key}' = {saved!r}: that option was removed "
                                  f"(only {only!r} remains)")
    return out


def config_from_dict(data: Mapping[str, Any]) -> Config:
    """Rebuilds (and validates) a `Config` saved with `Config.to_dict()`, e.g. in a run dir."""
    base = _read_toml(CONFIG_DIR / "base.toml")
    cfg = _build(Config, _merge(base, _without_retired(data), ""), "")
    check(cfg)
    return cfg


def with_overrides(cfg: Config, overrides: Mapping[str, Any]) -> Config:
    """`cfg` with dotted-key overrides applied (validated like `load_config`)."""
    if not overrides:
        return cfg
    data = _merge(cfg.to_dict(), _nest(overrides), "")
    cfg = _build(Config, data, "")
    check(cfg)
    return cfg


def parse_overrides(pairs: list[str]) -> dict[str, str]:
    """The CLI's `--set KEY=VALUE` pairs as overrides (values parsed on load)."""
    overrides = {}
    for pair in pairs:
        if "=" not in pair:
            raise ConfigError(f"--set expects key=value, got '{pair}'")
        key, value = pair.split("=", 1)
        overrides[key.strip()] = value.strip()
    return overrides


@functools.cache
def paper_tasks() -> tuple[TaskConfig, ...]:
    """The five paper tasks as `configs/<task>.toml` define them (omni draws their commands)."""
    return tuple(load_config(name).task for name in PAPER_TASKS)
