"""Go to goal: a pursuit law turns the torso pose and the current waypoint into an omni command.

    a1-navigate --checkpoint OMNI_RUN_OR_POLICY --waypoints "2,0 2,2 0,2"
        [--trials 20] [--max-steps 3000] [--seed 0] [--out DIR] [--video FILE.mp4]
    (or python -m a1_brax.navigate ...; policies/omni.msgpack and --skills policies name the
    shipped policies, a1_brax.resources.policy_path)

The pursuit law (`pursuit_command`), for the torso at (x, y) with heading yaw (from the MJX
state) and the current waypoint (x_w, y_w) at distance d:

    e    = wrap(atan2(y_w - y, x_w - x) - yaw)                  heading error, rad in [-pi, pi)
    W_z^ = clip(k_yaw * e, -w_max, w_max)                        rad/s
    V_x^ = v_max * max(cos e, 0) * min(1, d / slow_radius)       m/s
    V_y^ = 0

so the robot turns on the spot while the waypoint is abeam or behind, walks towards it as it
comes ahead, and slows down within slow_radius. A waypoint counts as reached within
reach_radius m, and the next one becomes the target; after the last, the command is zero.
Waypoints are given in the robot's start frame (start at the origin, facing +x).

Every trial runs the omni policy (deterministic) with full randomisation and pushes (k_c = 1);
the command is written into the state (`A1Env.with_command`: `info["command"]` and the
observation) before each step, and the env's own redraws are off (`task.resample_every = 0`).
All trials run in MJX (the only engine here), in one jitted `lax.scan` over control steps,
vmapped over trials. A trial ends where it falls, or where it leaves the box |x|, |y| <= max
|waypoint coordinate| + ARENA_MARGIN (the env's arena, set so). Output (JSON, Markdown, a PNG of the paths; default `<checkpoint dir>/navigate`):
reach rate (fraction of trials that reached every waypoint), per waypoint the fraction of trials
that reached it and the mean / std time from the start until they did (s), and the falls.
`run_navigation` does all of it; `main` only reads the command line.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from a1_brax import __version__, checkpoint, resources, runfiles
from a1_brax.cli_errors import ArgumentParser, InputError, cli, path_argument, policy_argument
from a1_brax.config import ConfigError
from a1_brax.env import A1Env
from a1_brax.robot import yaw

ARENA_MARGIN = 5.0  # m: a trial ends once |x| or |y| exceeds the farthest waypoint coordinate by this


@dataclasses.dataclass(frozen=True)
class PursuitGains:
    """The pursuit law's constants; the speeds lie inside omni's training ranges (configs/base.toml)."""

    v_max: float = 0.8  # m/s, top forward speed (the paper's forward task)
    w_max: float = 1.0  # rad/s, top yaw rate (the paper's turning tasks)
    k_yaw: float = 2.0  # rad/s per rad of heading error
    slow_radius: float = 0.5  # m, the forward speed falls linearly to zero within it
    reach_radius: float = 0.3  # m, a waypoint this close is reached

    def __post_init__(self):
        for field in dataclasses.fields(self):
            if not getattr(self, field.name) > 0:
                raise ConfigError(f"pursuit gain '{field.name}' must be > 0, got {getattr(self, field.name)!r}")


def wrap_angle(angle: jax.Array) -> jax.Array:
    """Angle(s) in rad wrapped to [-pi, pi)."""
    return (angle + jnp.pi) % (2 * jnp.pi) - jnp.pi


def pursuit_command(pose: jax.Array, waypoint: jax.Array, gains: PursuitGains) -> jax.Array:
    """(3,) the omni command (V_x^, V_y^, W_z^) (m/s, m/s, rad/s) towards `waypoint` (2,) m from
    the torso pose (x, y, yaw) (3,) (m, m, rad), both in the world frame."""
    delta = waypoint - pose[:2]
    heading_error = wrap_angle(jnp.arctan2(delta[1], delta[0]) - pose[2])
    w_z = jnp.clip(gains.k_yaw * heading_error, -gains.w_max, gains.w_max)
    slow = jnp.minimum(1.0, jnp.linalg.norm(delta) / gains.slow_radius)
    v_x = gains.v_max * jnp.maximum(jnp.cos(heading_error), 0.0) * slow
    return jnp.stack([v_x, jnp.zeros_like(v_x), w_z])


def waypoint_command(pose: jax.Array, waypoints: jax.Array, index: jax.Array, gains: PursuitGains) -> jax.Array:
    """(3,) the pursuit command towards `waypoints[index]` ((K, 2) m, world frame); zero once
    `index` == K (every waypoint reached)."""
    count = waypoints.shape[0]
    command = pursuit_command(pose, waypoints[jnp.minimum(index, count - 1)], gains)
    return jnp.where(index < count, command, 0.0)


def advance(index: jax.Array, reached_at: jax.Array, xy: jax.Array, waypoints: jax.Array,
            step: jax.Array, gains: PursuitGains) -> tuple[jax.Array, jax.Array]:
    """(index, reached_at) after a control step `step` (1-based) that ended with the torso at `xy`
    (2,): the current waypoint, if within `reach_radius`, is reached at `step` (reached_at (K,),
    -1 where not yet) and the next becomes the target."""
    count = waypoints.shape[0]
    distance = jnp.linalg.norm(waypoints[jnp.minimum(index, count - 1)] - xy)
    reached = (index < count) & (distance < gains.reach_radius)
    reached_at = jnp.where(reached & (jnp.arange(count) == index), step, reached_at)
    return index + reached, reached_at


def torso_pose(qpos: jax.Array) -> jax.Array:
    """(3,) x, y (m) and yaw (rad) of the torso from one world's qpos."""
    quat = qpos[3:7] / jnp.linalg.norm(qpos[3:7])
    return jnp.stack([qpos[0], qpos[1], yaw(quat)])


def _rotation(angle: jax.Array) -> jax.Array:
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.array([[c, -s], [s, c]])


SKILLS = ("forward", "turn_ccw", "turn_cw")  # the paper's specialists that `--skills` composes


def skill_index(command: jax.Array, gains: PursuitGains) -> jax.Array:
    """() which specialist acts on a pursuit command (3,): 0 `forward` while the waypoint is
    within 60 degrees of the heading (V_x^ >= v_max / 2 outside the slow radius), else 1
    `turn_ccw` (W_z^ > 0) or 2 `turn_cw`."""
    turn = jnp.where(command[2] > 0, 1, 2)
    return jnp.where(command[0] >= 0.5 * gains.v_max, 0, turn)


def paper_command(command: jax.Array, gains: PursuitGains) -> jax.Array:
    """(3,) a pursuit command snapped to the skill `skill_index` picks, as a paper command: walk
    straight at the pursuit's V_x^ ((V_x^, 0, 0), a forward_speed command) or turn on the spot at
    +-w_max ((0, 0, +-w_max), turn_ccw / turn_cw). For an omni policy that knows only the paper
    commands (a distilled one: a1_brax.distill); zero stays zero."""
    skill = skill_index(command, gains)
    snapped = jnp.stack([
        jnp.stack([command[0], 0.0, 0.0]),
        jnp.array([0.0, 0.0, gains.w_max]),
        jnp.array([0.0, 0.0, -gains.w_max]),
    ])[skill]
    return jnp.where(jnp.all(command == 0.0), 0.0, snapped)


def snapped_actor(act, gains: PursuitGains):
    """`act` fed with `paper_command` instead of the pursuit command."""
    return lambda state, command: act(state, paper_command(command, gains))


def omni_actor(env: A1Env, policy):
    """`act(state, command) -> (state, action)` for an omni policy: the command goes into the
    state (`info["command"]` and the observation) and the policy reads it."""
    def act(state, command):
        state = env.with_command(state, command)
        return state, policy(state.obs, jax.random.PRNGKey(0))[0]
    return act


def skill_actor(policies: tuple, gains: PursuitGains):
    """`act(state, command) -> (state, action)` that hands the step to one of the specialists
    (forward, turn_ccw, turn_cw; 49-dim observations, no command) by `skill_index`: the
    paper's section 6 idea of a higher level that picks among the learned skills."""
    def act(state, command):
        actions = jnp.stack([p(state.obs, jax.random.PRNGKey(0))[0] for p in policies])
        return state, actions[skill_index(command, gains)]
    return act


def parse_waypoints(text: str) -> np.ndarray:
    """(K, 2) waypoints (m) from "x,y x,y ..."; InputError (a ValueError) naming the bad entry."""
    points = []
    for k, item in enumerate(text.split(), 1):
        try:
            x, y = (float(v) for v in item.split(","))
        except ValueError:
            raise InputError(f"waypoint {k} '{item}' is not 'x,y' (metres, e.g. \"2,0 2,2\")") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise InputError(f"waypoint {k} '{item}' is not finite: give each waypoint as x,y in metres "
                             "(e.g. \"2,0 2,2\")")
        points.append((x, y))
    if not points:
        raise InputError("no waypoints given (e.g. --waypoints \"2,0 2,2 0,2\")")
    return np.array(points, np.float64)


def run_trials(env: A1Env, act, waypoints: np.ndarray, trials: int, max_steps: int,
               gains: PursuitGains = PursuitGains(), seed: int = 0, keep_qpos: bool = False) -> dict:
    """Runs `trials` worlds for `max_steps` control steps towards `waypoints` (K, 2) (start frame),
    `act(state, command) -> (state, action)` (`omni_actor` or `skill_actor`) acting.

    Returns numpy arrays: reached_at (trials, K) the control step after which each waypoint was
    reached (-1: never), fell (trials,), path (trials, max_steps + 1, 2) m in the start frame
    and, with `keep_qpos`, qpos (trials, max_steps, nq); both stop moving where a trial ends.
    """
    num_waypoints = len(waypoints)
    local = jnp.asarray(waypoints, jnp.float32)

    def trial(rng):
        state = env.with_curriculum(env.reset(rng), 1.0)
        start = torso_pose(state.pipeline_state.qpos)
        to_world = _rotation(start[2])
        targets = start[:2] + local @ to_world.T  # (K, 2) world frame

        def body(carry, t):
            state, index, alive, reached_at, xy, frame = carry
            command = waypoint_command(torso_pose(state.pipeline_state.qpos), targets, index, gains)
            state, action = act(state, command)
            state = env.step(state, action)
            # Where this step ended: the metrics are read before the automatic reset of a world
            # whose episode ended (its pipeline_state is then the new episode's).
            new_xy = jnp.stack([state.metrics["torso/x"], state.metrics["torso/y"]])
            fell = alive & (state.metrics["episode/fell"] > 0)
            moved = advance(index, reached_at, new_xy, targets, t + 1, gains)
            index, reached_at = jax.tree.map(lambda new, old: jnp.where(alive & ~fell, new, old),
                                             moved, (index, reached_at))
            still = alive & (state.done == 0)
            carry = (state, index, still, reached_at, jnp.where(alive, new_xy, xy),
                     jnp.where(still, state.pipeline_state.qpos, frame))
            return carry, (carry[4], fell, carry[5] if keep_qpos else None)

        init = (state, jnp.zeros((), jnp.int32), jnp.ones((), bool),
                jnp.full(num_waypoints, -1, jnp.int32), start[:2], state.pipeline_state.qpos)
        carry, (xy, fell, qpos) = jax.lax.scan(body, init, jnp.arange(max_steps))
        path = (jnp.concatenate([start[None, :2], xy]) - start[:2]) @ to_world  # world -> start frame
        return {"reached_at": carry[3], "fell": jnp.any(fell), "path": path}, qpos

    outs, qpos = jax.jit(jax.vmap(trial))(jax.random.split(jax.random.PRNGKey(seed), trials))
    result = {k: np.asarray(v) for k, v in outs.items()}
    if keep_qpos:
        result["qpos"] = np.asarray(qpos)
    return result


def summarize(waypoints: np.ndarray, trials: dict, ctrl_dt: float) -> dict:
    """Reach rate, falls, and per waypoint the reach fraction and the time to reach it (s, from
    the start; mean / std over the trials that reached it, None where none did)."""
    reached_at = trials["reached_at"]
    reached = reached_at >= 0
    per_waypoint = []
    for k, (x, y) in enumerate(waypoints):
        times = reached_at[reached[:, k], k] * ctrl_dt
        per_waypoint.append({
            "waypoint": [float(x), float(y)],
            "reach_fraction": float(reached[:, k].mean()),
            "time_s": {"mean": float(times.mean()), "std": float(times.std())} if times.size else None,
        })
    return {
        "trials": int(reached.shape[0]),
        "reach_rate": float(reached.all(axis=1).mean()),
        "falls": int(trials["fell"].sum()),
        "waypoints": per_waypoint,
    }


def markdown(summary: dict) -> str:
    lines = [f"reach rate {summary['reach_rate']:.2f} over {summary['trials']} trials, "
             f"{summary['falls']} fell", "",
             "| waypoint | x, y (m) | reached | time to reach (s) |", "|---|---|---|---|"]
    for k, w in enumerate(summary["waypoints"], 1):
        t = w["time_s"]
        time = f"{t['mean']:.2f} ± {t['std']:.2f}" if t else "-"
        lines.append(f"| {k} | {w['waypoint'][0]:g}, {w['waypoint'][1]:g} | {w['reach_fraction']:.2f} | {time} |")
    return "\n".join(lines) + "\n"


def plot_paths(waypoints: np.ndarray, paths: np.ndarray, reach_radius: float, path: Path) -> Path:
    """PNG of the trials' xy paths (start frame) with the waypoints and their reach circles."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 5))
    for p in paths:
        ax.plot(p[:, 0], p[:, 1], lw=0.8, alpha=0.6)
    ax.plot(0.0, 0.0, "ks", label="start")
    route = np.concatenate([np.zeros((1, 2)), waypoints])
    ax.plot(route[:, 0], route[:, 1], "r--", lw=0.8, label="route")
    for k, (x, y) in enumerate(waypoints, 1):
        ax.add_patch(plt.Circle((x, y), reach_radius, color="r", fill=False))
        ax.annotate(str(k), (x, y), textcoords="offset points", xytext=(6, 6), color="r")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, start frame)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    fig.tight_layout()
    runfiles.save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def run_navigation(waypoints: np.ndarray, checkpoint_path: Path | None = None, skills: Path | None = None, *,
                   trials: int = 20, max_steps: int = 3000, seed: int = 0, out_dir: Path | None = None,
                   video: Path | None = None, paper_commands: bool = False,
                   gains: PursuitGains = PursuitGains()) -> dict:
    """`trials` trials towards `waypoints` (K, 2) (start frame) of the omni policy at
    `checkpoint_path` (with `paper_commands`, fed `paper_command`), or of the specialists
    `skills`/<task>.msgpack (SKILLS, `skill_actor`); writes `out_dir/navigate.json` (returned),
    `navigate.md` (printed) and the paths' PNG, default `<checkpoint dir>/navigate`, and with
    `video` the first trial's video. Bad requests fail before the trials."""
    from a1_brax.evaluation import load_for_eval

    if trials < 1 or max_steps < 1:
        raise ConfigError(f"--trials and --max-steps must be >= 1, got {trials} and {max_steps}")
    if (checkpoint_path is None) == (skills is None):
        raise ConfigError("give an omni policy (--checkpoint) or the specialists (--skills), one of them")
    overrides = {"task.resample_every": 0, "env.episode_length": max_steps,
                 "env.arena_half_size": float(np.abs(waypoints).max()) + ARENA_MARGIN}
    if skills is not None:
        loaded = [load_for_eval(Path(skills) / f"{task}.msgpack", task, overrides) for task in SKILLS]
        cfg, env, _, update = loaded[0]
        act = skill_actor(tuple(policy for _, _, policy, _ in loaded), gains)
        source = skills
    else:
        cfg, env, policy, update = load_for_eval(checkpoint_path, None, overrides)
        if cfg.task.kind != "omni":
            raise checkpoint.CheckpointError(
                f"{checkpoint_path} holds a policy for task '{cfg.task.name}' ({env.observation_size} "
                "observations); navigation needs an omni policy (52 observations ending in the command "
                "(V_x^, V_y^, W_z^)): make train TASK=omni, or --skills policies")
        act = omni_actor(env, policy)
        if paper_commands:
            act = snapped_actor(act, gains)
        source = checkpoint_path
    out_dir = out_dir or resources.output_dir(source, "navigate")
    runfiles.ensure_writable_dir(out_dir, "--out")  # before the trials, not after
    if video is not None:
        runfiles.ensure_writable_dir(Path(video).parent, "--video")
    print(f"navigating {len(waypoints)} waypoints (policy after {update} updates) on {jax.devices()[0]}: "
          f"{trials} trials of up to {max_steps} steps, k_c = 1", flush=True)
    outcome = run_trials(env, act, waypoints, trials, max_steps, gains, seed, keep_qpos=video is not None)
    summary = summarize(waypoints, outcome, cfg.env.ctrl_dt)
    figure = plot_paths(waypoints, outcome["path"], gains.reach_radius, out_dir / "navigate_paths.png")
    result = {"checkpoint": str(source), "skills": skills is not None,
              "paper_commands": paper_commands, "update": update, "device": str(jax.devices()[0]),
              "engine": "mjx", "max_steps": max_steps, "ctrl_dt": cfg.env.ctrl_dt, "seed": seed,
              "gains": dataclasses.asdict(gains), **summary, "figure": str(figure)}
    if video is not None:
        from a1_brax import render

        every = 2
        frames = render.render_frames(env, outcome["qpos"][0], every=every)
        render.write_video(frames, video, fps=1.0 / (cfg.env.ctrl_dt * every))
        result["video"] = str(video)
    runfiles.atomic_write(out_dir / "navigate.json", json.dumps(result, indent=2) + "\n")
    table = markdown(summary)
    runfiles.atomic_write(out_dir / "navigate.md", table)
    print(table)
    print(f"wrote {out_dir / 'navigate.json'}, {figure}")
    return result


@cli
def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(description="Drive an omni A1 policy through waypoints with a pursuit law.")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoint", type=policy_argument, help="omni run directory or policy.msgpack")
    source.add_argument("--skills", type=policy_argument, metavar="DIR",
                        help=f"instead of omni: the specialists {', '.join(SKILLS)} (DIR/<task>.msgpack, "
                             "e.g. policies), one picked per step by the pursuit command")
    parser.add_argument("--waypoints", required=True,
                        help='"x,y x,y ..." in m, in the start frame (start at 0,0 facing +x); a first '
                             'waypoint with a minus sign reads as --waypoints "-1,0" or --waypoints=-1,0')
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--max-steps", type=int, default=3000, help="control steps per trial")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=path_argument, default=None,
                        help="default: <checkpoint dir>/navigate, ./navigate for the shipped policies")
    parser.add_argument("--video", type=path_argument, default=None, help="render the first trial to FILE (.mp4 or .gif)")
    parser.add_argument("--paper-commands", action="store_true",
                        help="send the omni policy the pursuit command snapped to a paper command "
                             "(walk straight or turn on the spot at 1 rad/s), as --skills picks them")
    parser.add_argument("--version", action="version", version=f"a1_brax {__version__}")
    args = parser.parse_args(argv)
    run_navigation(parse_waypoints(args.waypoints), args.checkpoint, args.skills, trials=args.trials,
                   max_steps=args.max_steps, seed=args.seed, out_dir=args.out, video=args.video,
                   paper_commands=args.paper_commands)
    return 0

if __name__ == "__main__":
    sys.exit(main())
