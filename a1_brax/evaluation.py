"""Evaluation as in the paper's section 5: Table 3 rows, Fig. 4 sweeps, videos, native MuJoCo.

`evaluate` is what `a1-eval` (a1_brax/eval.py) runs: it loads a policy (`load_for_eval`), rolls
out its episodes (`rollout_episodes`, or `native.rollout_episodes` in the C engine), scores them
(`summarize`, `markdown_rows`) and writes the JSON and Markdown, a Fig. 4 sweep and a video.

Every episode runs the deterministic policy for up to `env.episode_length` steps with the paper's
full randomisation and pushes (k_c = 1) and the default fall rule, whatever the policy was trained
with (overrides such as `randomization.KEY` or `env.fall_on_knee_contact` change them), all
episodes in parallel in one jitted rollout. Only each world's first episode counts; both engines
sum it with the same tally (tally.py).

An omni policy (configs/omni.toml) runs on any task: on `forward` it is scored with forward's
reward, termination and metrics, its observation carrying forward's command as the 3-vector
(V^, 0, 0) (`task.command_obs = "vector"`), so that its row compares with the specialist's. A
specialist is refused on another task. Every row also reports the mean absolute tracking error
of each command axis (V_x, V_y in m/s, W_z in rad/s).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from a1_brax import __version__, backend, checkpoint, networks as nets, resources, rewards, runfiles, runs, symmetry, tasks
from a1_brax.tally import start_tally, tally_results, tally_step
from a1_brax.config import Config, ConfigError, available_tasks, as_scored, load_config, with_overrides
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
                  step: int | None = None, mirror: bool = False, batch: int = 1):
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
    cfg = fit_batch(with_overrides(as_scored(cfg), overrides or {}), batch)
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


def fit_batch(cfg: Config, batch: int) -> Config:
    """`cfg` with `env.num_worlds` raised, where below `batch`, to its smallest multiple that is
    at least `batch`: MJX-Warp sizes its contact pool for `env.num_worlds` worlds a step
    (backend.make_data), and a multiple keeps every divisibility the config was checked for."""
    worlds = cfg.env.num_worlds
    if batch <= worlds:
        return cfg
    return with_overrides(cfg, {"env.num_worlds": -(-batch // worlds) * worlds})


def rollout_episodes(env: A1Env, policy, num_episodes: int, seed: int = 0,
                     commands: np.ndarray | None = None, gamma: float = 0.998) -> dict:
    """Runs `num_episodes` worlds to their first episode end (or the time limit) at k_c = 1.

    Returns per-episode numpy arrays: return, discounted_return, steps, fell, distance_x,
    distance_y, mean tracked velocity, mean absolute tracking error per command axis
    (`tracking_error_vx`, `_vy`, `_wz`), per-term reward sums, the deepest penetration of a
    non-foot geom below the floor (`max_penetration`, m), the steps with a knee on the floor
    (`knee_steps`) and the last command. `commands` (num_episodes,) or (num_episodes, 3)
    replaces the sampled first commands. With MJX-Warp, `num_episodes` may not exceed
    `env.cfg.env.num_worlds` (its contact pool's size; `fit_batch` raises it).
    """
    horizon = env.cfg.env.episode_length
    if backend.resolve_impl(env.cfg.env.impl) == "warp" and num_episodes > env.cfg.env.num_worlds:
        raise ConfigError(f"{num_episodes} episodes in one MJX-Warp rollout need env.num_worlds >= "
                          f"{num_episodes} (now {env.cfg.env.num_worlds}), which sizes its contact pool")

    def run(rng):
        k_reset, _ = jax.random.split(rng)  # (the split keeps earlier results reproducible)
        state = jax.vmap(env.reset)(jax.random.split(k_reset, num_episodes))
        state = env.with_curriculum(state, 1.0)
        if commands is not None:
            state = env.with_command(state, commands)
        start_xy = state.pipeline_state.qpos[:, :2]

        def body(carry, t):
            state, tally = carry
            action, _ = policy(state.obs, jax.random.PRNGKey(0))
            state = jax.vmap(env.step)(state, action)
            metrics = state.metrics
            tally = tally_step(
                tally, t, gamma, reward=metrics["reward/total"], fell=metrics["episode/fell"],
                ended=state.done != 0, tracked=metrics["velocity/tracked"],
                penetration=metrics["contact/penetration"], knee=metrics["contact/knee"],
                xy=jnp.stack([metrics["torso/x"], metrics["torso/y"]], axis=-1),
                terms={k: metrics[f"reward/{k}"] for k in rewards.TERMS},
                errors=[metrics[f"velocity/error_{axis}"] for axis in tasks.COMMAND_AXES])
            return (state, tally), None

        (state, tally), _ = jax.lax.scan(body, (state, start_tally(start_xy)),
                                         jnp.arange(horizon, dtype=jnp.float32))
        return tally, start_xy, state.info["command"] if commands is None else jnp.asarray(commands)

    return tally_results(*jax.device_get(jax.jit(run)(jax.random.PRNGKey(seed))))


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




ENGINES = ("mjx", "mujoco", "both")


def evaluate(checkpoint_path: Path | None = None, task: str | None = None, *, episodes: int = 100,
             seed: int = 0, out_dir: Path | None = None, engine: str = "mjx", sweep_speeds: bool = False,
             video: Path | None = None, video_steps: int = 500, compare_paper: bool = False,
             overrides: dict | None = None, step: int | None = None, mirror: bool = False) -> dict:
    """Scores a policy (`load_for_eval`: a run directory or policy file, default the shipped
    policy of `task`, else forward's) over `episodes` episodes in `engine` (one of ENGINES) and
    writes `out_dir/<task>.json` (returned) and `.md` (printed); default `out_dir`: the
    checkpoint's `eval/` folder (`eval-mirrored/` with `mirror`), ./eval for a shipped policy.
    `sweep_speeds` adds Fig. 4 (forward_speed only), `video` renders `video_steps` steps of one
    episode. Every bad request fails (ConfigError, CheckpointError) before the first rollout."""
    if task is not None and task not in available_tasks():
        raise ConfigError(f"unknown task '{task}'; valid tasks: {', '.join(available_tasks())}")
    if episodes < 1:
        raise ConfigError(f"episodes must be a whole number >= 1, got {episodes}")
    if engine not in ENGINES:
        raise ConfigError(f"unknown engine '{engine}'; one of: {', '.join(ENGINES)}")
    if checkpoint_path is None:
        checkpoint_path = resources.shipped_policy(task or "forward")
        if not checkpoint_path.is_file():
            raise checkpoint.CheckpointError(f"no shipped policy for {task or 'forward'}: "
                                             "give --checkpoint RUN_DIR")
    cfg, env, policy, update = load_for_eval(checkpoint_path, task, overrides, step, mirror, batch=episodes)
    if sweep_speeds and cfg.task.kind != "speed":
        raise ConfigError(f"--sweep-speeds needs the forward_speed task, not '{cfg.task.name}'")
    out_dir = out_dir or resources.output_dir(checkpoint_path, "eval-mirrored" if mirror else "eval")
    runfiles.ensure_writable_dir(out_dir, "--out")
    if video is not None:
        runfiles.ensure_writable_dir(Path(video).parent, "--video")
    seen_as = " (command observed as a 3-vector)" if cfg.task.command_obs == "vector" else ""
    seen_as += " (the policy's mirror image)" if mirror else ""
    print(f"evaluating {cfg.task.name}{seen_as} (policy after {update} updates) on robot {cfg.env.robot}, "
          f"{jax.devices()[0]}, {backend.impl_name(cfg.env.impl)}: {episodes} episodes of up to {cfg.env.episode_length} steps, k_c = 1", flush=True)
    rows = []
    if engine in ("mjx", "both"):
        rows.append(summarize(cfg, rollout_episodes(env, policy, episodes, seed), "mjx"))
    if engine in ("mujoco", "both"):
        from a1_brax import native

        rows.append(summarize(cfg, native.rollout_episodes(env, policy, episodes, seed), "mujoco"))
    for row in rows:
        row["mirrored"] = mirror
    result = {"task": cfg.task.name, "update": update, "device": str(jax.devices()[0]), "rows": rows}
    if sweep_speeds:
        result.update(speed_sweep(env, policy, max(episodes // len(SWEEP_SPEEDS), 1), seed, out_dir))
    if video is not None:
        from a1_brax import render

        render.render_policy_video(env, policy, video, steps=video_steps, seed=seed)
        result["video"] = str(video)
    runfiles.atomic_write(out_dir / f"{cfg.task.name}.json", json.dumps(result, indent=2) + "\n")
    table = markdown_rows(rows, compare_paper)
    runfiles.atomic_write(out_dir / f"{cfg.task.name}.md", table)
    print(table)
    print(f"wrote {out_dir / (cfg.task.name + '.json')}")
    return result
