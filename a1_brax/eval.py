"""Evaluation as in the paper's section 5: Table 3 rows, Fig. 4 sweeps, videos, native MuJoCo.

    a1-eval --task forward [--checkpoint runs/forward-...] [--episodes 100]
        [--out DIR] [--engine mjx|mujoco|both] [--sweep-speeds] [--video FILE.mp4]
        [--compare-paper]        (or python -m a1_brax.eval ...)

Without --checkpoint it evaluates the task's shipped policy (policies/<task>.msgpack); a
checkpoint path resolves as `a1_brax.resources.policy_path` says.

Every episode runs the deterministic policy for up to `env.episode_length` steps with the paper's
full randomisation and pushes (k_c = 1) and the default fall rule, whatever the policy was trained
with (`--set randomization.KEY=...` or `--set env.fall_on_knee_contact=...` change them), all episodes in parallel in one jitted rollout. Only each
world's first episode counts.

An omni policy (configs/omni.toml) runs on any task: `--task forward` evaluates it with forward's
reward, termination and metrics, its observation carrying forward's command as the 3-vector
(V^, 0, 0) (`task.command_obs = "vector"`), so that its row compares with the specialist's. A
specialist is refused on another task. Every row also reports the mean absolute tracking error
of each command axis (V_x, V_y in m/s, W_z in rad/s).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from a1_brax import __version__, checkpoint, networks as nets, resources, rewards, runfiles, runs, symmetry, tasks
from a1_brax.cli_errors import ArgumentParser, cli, path_argument, policy_argument
from a1_brax.config import (ROBOTS, Config, ConfigError, available_tasks, load_config, as_scored,
                            with_overrides)
from a1_brax.env import A1Env, make_env

PAPER_TABLE3 = {  # mean, std (the paper's Table 3)
    "forward": {"return": (529, 124), "steps": (3263, 633)},
    "backward": {"return": (508, 98), "steps": (3136, 545)},
    "turn_cw": {"return": (85, 219), "steps": (2057, 1208)},
    "turn_ccw": {"return": (165, 155), "steps": (2095, 1325)},
}
SWEEP_SPEEDS = tuple(np.round(np.arange(0.1, 1.01, 0.1), 2))  # m/s, Fig. 4's range


def omni_on_task(cfg: Config, task: str) -> Config:
    """An omni policy's config acting in `task`: that task's section of configs/<task>.toml
    (its command and velocity reward), the command observed as the 3-vector; the rest (physics,
    episode end, reward weights, observation scales, network) is the policy's."""
    return with_overrides(dataclasses.replace(cfg, task=load_config(task).task), {"task.command_obs": "vector"})


def load_for_eval(checkpoint_path: Path, task: str | None, overrides: dict | None = None,
                  step: int | None = None, mirror: bool = False):
    """(cfg, env, policy, update) of a saved policy: its config as every policy is scored
    (`config.as_scored`: the paper's randomisation and the default fall rule, whatever it was
    trained with, e.g. `--profile robust`) and then `overrides`, the env it acts in, the deterministic
    `policy(obs, rng) -> (action, extras)` and the update it was saved at. `task`, if given, must be the policy's task, unless the policy is omni's (`omni_on_task`).
    With `step`, the policy comes from the run's full checkpoint of that update instead of its
    latest `policy.msgpack`. With `mirror`, the policy's left-right mirror image
    (symmetry.py) acts instead, in the mirror of the policy's task (turn_cw <-> turn_ccw, the
    policy's own task section with the direction negated; the others mirror onto themselves);
    `task`, if given, must be that one (or any, for an omni policy)."""
    if step is None:
        cfg, params, normalizer, update = checkpoint.load_policy(checkpoint_path)
    else:
        cfg, params, normalizer, update = runs.policy_from_checkpoint(checkpoint_path, step)
    own = symmetry.mirror_task(cfg.task) if mirror else cfg.task
    if task is not None and task != own.name:
        if cfg.task.kind != "omni":
            raise checkpoint.CheckpointError(
                f"{checkpoint_path} holds a policy for task '{cfg.task.name}', "
                + (f"whose mirror image performs '{own.name}', " if mirror else "")
                + f"not '{task}' (only an omni policy runs on another task)")
        cfg = omni_on_task(cfg, task)
    else:
        cfg = dataclasses.replace(cfg, task=own)
    cfg = with_overrides(as_scored(cfg), overrides or {})
    env = make_env(cfg)
    obs_size = int(np.asarray(normalizer.mean).shape[0])
    if obs_size != env.observation_size:
        raise checkpoint.CheckpointError(
            f"{checkpoint_path}: policy takes {obs_size} observations, the env gives {env.observation_size}")
    networks = nets.make_networks(env.action_size, cfg.ppo)
    try:
        policy = nets.make_policy(networks, jax.tree.map(jnp.asarray, normalizer),
                                  jax.tree.map(jnp.asarray, params), deterministic=True)
        jax.eval_shape(policy, jnp.zeros(obs_size), jax.random.PRNGKey(0))
    except Exception as err:
        raise checkpoint.CheckpointError(
            f"{checkpoint_path}: parameters do not fit the config's network ({err})") from err
    if mirror:
        policy = symmetry.mirror_policy(cfg.task, policy)
    return cfg, env, policy, update


def rollout_episodes(env: A1Env, policy, num_episodes: int, seed: int = 0,
                     commands: np.ndarray | None = None, gamma: float = 0.998) -> dict:
    """Runs `num_episodes` worlds to their first episode end (or the time limit) at k_c = 1.

    Returns per-episode numpy arrays: return, discounted_return, steps, fell, distance_x,
    distance_y, mean tracked velocity, mean absolute tracking error per command axis
    (`tracking_error_vx`, `_vy`, `_wz`), per-term reward sums, the deepest penetration of a
    non-foot geom below the floor (`max_penetration`, m) and the steps with a knee on the floor
    (`knee_steps`). `commands` (num_episodes,)
    or (num_episodes, 3) replaces the sampled first commands.
    """
    cfg = env.cfg
    horizon = cfg.env.episode_length

    def run(rng):
        k_reset, _ = jax.random.split(rng)  # (the split keeps earlier results reproducible)
        state = jax.vmap(env.reset)(jax.random.split(k_reset, num_episodes))
        state = env.with_curriculum(state, 1.0)
        if commands is not None:
            state = env.with_command(state, commands)
        start_xy = state.pipeline_state.qpos[:, :2]
        zeros = jnp.zeros(num_episodes)
        acc = {
            "alive": jnp.ones(num_episodes, bool), "return": zeros, "discounted_return": zeros,
            "steps": zeros, "fell": zeros, "tracked_velocity_sum": zeros,
            "max_penetration": zeros, "knee_steps": zeros,
            "x": start_xy[:, 0], "y": start_xy[:, 1],
            **{f"reward/{k}": zeros for k in rewards.TERMS},
            **{f"error_sum_{axis}": zeros for axis in tasks.COMMAND_AXES},
        }

        def body(carry, t):
            state, acc = carry
            action, _ = policy(state.obs, jax.random.PRNGKey(0))
            state = jax.vmap(env.step)(state, action)
            alive = acc["alive"]
            a = alive.astype(jnp.float32)
            new = dict(acc)
            reward = state.metrics["reward/total"]  # the paper's reward, never clipped
            new["return"] = acc["return"] + a * reward
            new["discounted_return"] = acc["discounted_return"] + a * gamma**t * reward
            new["steps"] = acc["steps"] + a
            new["fell"] = jnp.where(alive, state.metrics["episode/fell"], acc["fell"])
            new["tracked_velocity_sum"] = acc["tracked_velocity_sum"] + a * state.metrics["velocity/tracked"]
            new["max_penetration"] = jnp.maximum(acc["max_penetration"], a * state.metrics["contact/penetration"])
            new["knee_steps"] = acc["knee_steps"] + a * state.metrics["contact/knee"]
            new["x"] = jnp.where(alive, state.metrics["torso/x"], acc["x"])
            new["y"] = jnp.where(alive, state.metrics["torso/y"], acc["y"])
            for k in rewards.TERMS:
                new[f"reward/{k}"] = acc[f"reward/{k}"] + a * state.metrics[f"reward/{k}"]
            for axis in tasks.COMMAND_AXES:
                new[f"error_sum_{axis}"] = acc[f"error_sum_{axis}"] + a * state.metrics[f"velocity/error_{axis}"]
            new["alive"] = alive & (state.done == 0)
            return (state, new), None

        (state, acc), _ = jax.lax.scan(body, (state, acc), jnp.arange(horizon, dtype=jnp.float32))
        acc["distance_x"] = acc["x"] - start_xy[:, 0]
        acc["distance_y"] = acc["y"] - start_xy[:, 1]
        acc["command"] = state.info["command"] if commands is None else jnp.asarray(commands)
        return acc

    out = jax.device_get(jax.jit(run)(jax.random.PRNGKey(seed)))
    out = {k: np.asarray(v) for k, v in out.items() if k not in ("alive", "x", "y")}
    out["mean_tracked_velocity"] = out.pop("tracked_velocity_sum") / np.maximum(out["steps"], 1)
    for axis in tasks.COMMAND_AXES:
        out[f"tracking_error_{axis}"] = out.pop(f"error_sum_{axis}") / np.maximum(out["steps"], 1)
    return out


def mean_std(x: np.ndarray) -> dict:
    return {"mean": float(np.mean(x)), "std": float(np.std(x))}


MIN_PATH_LENGTH = 1.0  # m: shorter walks (an early fall, standing) have no straightness


def _straightness(cfg: Config, displacement: np.ndarray, path_length: np.ndarray) -> dict | None:
    """Mean +- std over the episodes that walked at least MIN_PATH_LENGTH of displacement over
    path length, for the tasks that walk along body x (linear, speed); None for the others. The
    path length counts the tracked body-x speed only, so sideways drift can push it past 1."""
    walked = path_length >= MIN_PATH_LENGTH
    if cfg.task.kind not in ("linear", "speed") or not walked.any():
        return None
    return mean_std(displacement[walked] / path_length[walked])


def summarize(cfg: Config, episodes: dict, engine: str) -> dict:
    """The Table 3 row and the extra metrics of one task and engine."""
    steps = episodes["steps"]
    displacement = np.hypot(episodes["distance_x"], episodes["distance_y"])
    path_length = np.abs(episodes["mean_tracked_velocity"]) * steps * cfg.env.ctrl_dt
    return {
        "task": cfg.task.name,
        "robot": cfg.env.robot,
        "engine": engine,
        "episodes": int(steps.shape[0]),
        "discounted_return": mean_std(episodes["discounted_return"]),
        "return": mean_std(episodes["return"]),
        "steps": mean_std(steps),
        "falls": int(episodes["fell"].sum()),
        # Ended early without a fall: the torso left the arena (env.arena_half_size), a truncation.
        "arena_exits": int(np.sum((episodes["fell"] == 0) & (steps < cfg.env.episode_length))),
        "command_obs": cfg.task.command_obs,
        "desired_velocity": float(cfg.task.desired_speed) if cfg.task.kind in ("linear", "turn") else None,
        "tracked_velocity": mean_std(episodes["mean_tracked_velocity"]),
        "tracking_error": {axis: mean_std(episodes[f"tracking_error_{axis}"]) for axis in tasks.COMMAND_AXES},
        # m: each episode's deepest point of a non-foot geom below the floor; the worst episode
        "max_penetration": {**mean_std(episodes["max_penetration"]), "max": float(np.max(episodes["max_penetration"]))},
        "knee_contact_fraction": float(np.sum(episodes["knee_steps"]) / max(np.sum(steps), 1)),
        "distance_x": mean_std(episodes["distance_x"]),
        # m from the start to the end, straight; over the path's length (the tracked speed x the
        # episode's time), the straightness of a linear task's walk: 1 straight, near 0 circling
        "displacement": mean_std(displacement),
        "straightness": _straightness(cfg, displacement, path_length),
        "reward_terms_per_step": {
            k: float(np.sum(episodes[f"reward/{k}"]) / max(np.sum(steps), 1)) for k in rewards.TERMS},
    }


def markdown_rows(rows: list[dict], compare_paper: bool) -> str:
    lines = ["| task | robot | engine | episodes | discounted return | return | steps | falls | arena exits "
             "| tracked velocity | abs. error V_x / V_y / W_z | deepest non-foot point (mm) | knee on floor |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    fmt = lambda d, p=0: f"{d['mean']:.{p}f} ± {d['std']:.{p}f}"
    for r in rows:
        errors = " / ".join(f"{r['tracking_error'][axis]['mean']:.2f}" for axis in tasks.COMMAND_AXES)
        task = f"{r['task']} (3-vector command)" if r["command_obs"] == "vector" else r["task"]  # omni_on_task
        task += " (mirror image)" if r.get("mirrored") else ""
        lines.append(f"| {task} | {r['robot']} | {r['engine']} | {r['episodes']} | {fmt(r['discounted_return'])} | "
                     f"{fmt(r['return'])} | {fmt(r['steps'])} | {r['falls']} | {r.get('arena_exits', '-')} "
                     f"| {fmt(r['tracked_velocity'], 2)} "
                     f"| {errors} | {1000 * r['max_penetration']['max']:.1f} "
                     f"| {100 * r['knee_contact_fraction']:.1f} % |")
    for task in dict.fromkeys(r["task"] for r in rows):
        paper = PAPER_TABLE3.get(task)
        if compare_paper and paper:
            lines.append(f"| {task} | - | paper (Raisim) | 100 | {paper['return'][0]} ± {paper['return'][1]} | "
                         f"- | {paper['steps'][0]} ± {paper['steps'][1]} | - | - | - | - | - | - |")
    return "\n".join(lines) + "\n"


def speed_sweep(env: A1Env, policy, episodes_per_speed: int, seed: int, out_dir: Path) -> dict:
    """Fig. 4: achieved V_x and distance travelled vs. target speed; writes PNGs and JSON."""
    speeds = np.repeat(np.array(SWEEP_SPEEDS, np.float32), episodes_per_speed)
    eps = rollout_episodes(env, policy, len(speeds), seed=seed, commands=speeds)
    table = []
    for v in SWEEP_SPEEDS:
        sel = np.isclose(speeds, v)
        table.append({"target_speed": float(v),
                      "achieved_speed": mean_std(eps["mean_tracked_velocity"][sel]),
                      "distance": mean_std(eps["distance_x"][sel]),
                      "steps": mean_std(eps["steps"][sel])})
    _plot_sweep(table, out_dir)
    return {"sweep": table}


def _plot_sweep(table: list[dict], out_dir: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v = [r["target_speed"] for r in table]
    for key, ylabel, name, ideal in [
        ("achieved_speed", "achieved V_x (m/s)", "fig4a_speed.png", True),
        ("distance", "distance travelled (m)", "fig4b_distance.png", False),
    ]:
        fig, ax = plt.subplots(figsize=(4.5, 3.5))
        mean = np.array([r[key]["mean"] for r in table])
        std = np.array([r[key]["std"] for r in table])
        ax.errorbar(v, mean, yerr=std, marker="o", capsize=3, label="a1_brax")
        if ideal:
            ax.plot(v, v, "k--", label="ideal")
        ax.set_xlabel("target speed (m/s)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        runfiles.save_figure(fig, out_dir / name, dpi=120)
        plt.close(fig)


def _positive_int(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got '{text}'")
    return int(text)


@cli
def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(description="Evaluate a trained A1 policy as in the paper.")
    parser.add_argument("--task", default=None, help=f"one of: {', '.join(available_tasks())} "
                        "(checked against the policy; an omni policy runs on any)")
    parser.add_argument("--checkpoint", type=policy_argument, default=None,
                        help="run directory or policy.msgpack (default: the task's shipped policy)")
    parser.add_argument("--step", type=int, default=None,
                        help="evaluate the run's checkpoint of this update (default: its latest policy)")
    parser.add_argument("--episodes", type=_positive_int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=path_argument, default=None,
                        help="default: <checkpoint dir>/eval, or ./eval for a shipped policy "
                        "(eval-mirrored with --mirror)")
    parser.add_argument("--engine", choices=("mjx", "mujoco", "both"), default="mjx")
    parser.add_argument("--sweep-speeds", action="store_true", help="Fig. 4 (forward_speed only)")
    parser.add_argument("--video", type=path_argument, default=None, help="render one episode to FILE (.mp4 or .gif)")
    parser.add_argument("--video-steps", type=int, default=500)
    parser.add_argument("--compare-paper", action="store_true")
    parser.add_argument("--robot", choices=ROBOTS, default=None,
                        help="evaluate on this robot model instead of the one the policy was trained on "
                        "(the same as --set env.robot=ROBOT)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override the saved config, e.g. --set env.episode_length=1000")
    parser.add_argument("--mirror", action="store_true",
                        help="evaluate the policy's left-right mirror image on its mirror task "
                        "(turn_cw <-> turn_ccw; the others on their own)")
    parser.add_argument("--version", action="version", version=f"a1_brax {__version__}")
    args = parser.parse_args(argv)
    from a1_brax.config import parse_overrides

    if args.task is not None and args.task not in available_tasks():
        raise ConfigError(f"unknown task '{args.task}'; valid tasks: {', '.join(available_tasks())}")
    if args.checkpoint is None:
        args.checkpoint = resources.shipped_policy(args.task or "forward")
        if not args.checkpoint.is_file():
            raise checkpoint.CheckpointError(f"no shipped policy for {args.task or 'forward'}: "
                                             "give --checkpoint RUN_DIR")
    overrides = parse_overrides(args.overrides)
    if args.robot is not None:
        overrides["env.robot"] = args.robot
    cfg, env, policy, update = load_for_eval(args.checkpoint, args.task, overrides, args.step, args.mirror)
    if args.sweep_speeds and cfg.task.kind != "speed":  # before the rollouts, not after
        raise ConfigError(f"--sweep-speeds needs the forward_speed task, not '{cfg.task.name}'")
    out_dir = args.out or resources.output_dir(args.checkpoint, "eval-mirrored" if args.mirror else "eval")
    runfiles.ensure_writable_dir(out_dir, "--out")  # before the rollouts, not after
    if args.video is not None:
        runfiles.ensure_writable_dir(args.video.parent, "--video")
    seen_as = " (command observed as a 3-vector)" if cfg.task.command_obs == "vector" else ""
    seen_as += " (the policy's mirror image)" if args.mirror else ""
    print(f"evaluating {cfg.task.name}{seen_as} (policy after {update} updates) on robot {cfg.env.robot}, "
          f"{jax.devices()[0]}: "
          f"{args.episodes} episodes of up to {cfg.env.episode_length} steps, k_c = 1", flush=True)
    rows = []
    if args.engine in ("mjx", "both"):
        rows.append(summarize(cfg, rollout_episodes(env, policy, args.episodes, args.seed), "mjx"))
    if args.engine in ("mujoco", "both"):
        from a1_brax import native

        rows.append(summarize(cfg, native.rollout_episodes(env, policy, args.episodes, args.seed), "mujoco"))
    for row in rows:
        row["mirrored"] = args.mirror
    result = {"task": cfg.task.name, "update": update, "device": str(jax.devices()[0]), "rows": rows}
    if args.sweep_speeds:
        result.update(speed_sweep(env, policy, max(args.episodes // len(SWEEP_SPEEDS), 1), args.seed, out_dir))
    if args.video is not None:
        from a1_brax import render

        render.render_policy_video(env, policy, args.video, steps=args.video_steps, seed=args.seed)
        result["video"] = str(args.video)
    runfiles.atomic_write(out_dir / f"{cfg.task.name}.json", json.dumps(result, indent=2) + "\n")
    table = markdown_rows(rows, args.compare_paper)
    runfiles.atomic_write(out_dir / f"{cfg.task.name}.md", table)
    print(table)
    print(f"wrote {out_dir / (cfg.task.name + '.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
