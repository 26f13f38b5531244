"""Speed benchmark on one device: the raw env ceiling, our PPO trainer, and brax's own PPO.

    python experiments/bench.py                                   # worlds 100 1024 4096 8192 16384
    python experiments/bench.py --worlds 4096 --steps 100 --updates 3 --task forward
    python experiments/bench.py --worlds 4 --steps 5 --updates 1 --set ppo.hidden_sizes=[16,16]
    make bench

For every world count N (in the order given), three sections, each guarded (an error is recorded
in the results and the other sections still run):

1. `raw`: control steps/s of `jax.vmap(env.step)` inside one `lax.scan` of `--steps` steps,
   Gaussian actions with the policy's initial std (`exp(ppo.init_log_std)`; `--action-std`),
   randomisation and pushes on, auto-reset included. Compile (+ first run) timed apart from
   the timed second call.
2. `ours`: env steps/s of `Trainer.run(ts, --updates)` (jitted, static n, state donated, AOT
   compiled so the compile time is separate), `train.rollout_steps = --rollout-steps` (32).
   Then `Trainer.rollout`, `Trainer.samples` (advantages) and `Trainer.learn` jitted and timed alone:
   the rollout/update split (XLA fuses them inside `run`, so the parts need not add up exactly).
   `time_to_first_update_s` = make_train + init + compile + first call of `run`.
3. `brax`: `brax.training.agents.ppo.train.train` driving our env (one device, wrap_env=False,
   our env wrapped only in brax's `VmapWrapper` plus the info fields brax's rollout reads).
   Same N, unroll_length = rollout steps, batch_size * num_minibatches = N (one unroll per world
   per update, the same number of transitions per minibatch as ours), num_updates_per_batch =
   ppo.num_epochs, the same MLP sizes and activation, adaptive-KL LR, obs normalisation on.
   num_evals = 3 with run_evals = False: two training epochs of `--updates` updates each and
   no evaluation rollouts; the first epoch includes brax's compile, the second is the steady
   rate (`training/sps` that brax reports to progress_fn).

Peak device memory is `memory_stats()['peak_bytes_in_use']` read after each section (a running
maximum over the process, so it is the peak of everything so far; null on CPU).

Writes `<out-dir>/bench-<card>-<YYYY-MM-DD>[-k].json` and `.md` after every section, so a run
cut short keeps what it measured; the Markdown table is printed last. `--max-seconds` (default
540, to fit a 10-minute command) skips the sections and world counts left once exceeded; a
section that has started is not interrupted. Every section compiles for its own N (the env
step, `run`, `rollout`, `learn`, brax's epoch), so on a GPU split the default world list over
several calls (`--worlds 100 1024 4096`, then `--worlds 8192 16384`), or pass `--no-split`;
`--sections raw ours` / `--skip-brax` choose sections; `--compile-cache DIR` turns on JAX's
persistent compilation cache (compile times of a rerun are then cache loads).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import functools
import gc
import json
import math
import platform
import re
import subprocess
import sys
import time
import traceback
from pathlib import Path

import jax
import jax.numpy as jnp

ROOT = Path(__file__).resolve().parent.parent

from a1_brax import load_config, make_env  # noqa: E402
from a1_brax.config import parse_overrides  # noqa: E402
from a1_brax.trainer import make_train  # noqa: E402

SECTIONS = ("raw", "ours", "brax")


# --- brax compatibility shims (benchmark only) ---------------------------------------------
def install_jax_shims() -> list[str]:
    """brax 0.14.2's PPO calls `jax.device_put_replicated(tree, devices)`, which current JAX
    has removed. Replace it by stacking each leaf len(devices) times along a new leading axis,
    sharded over `devices` on a mesh whose axis is brax's pmap axis name ('i').

    The axis name matters: in current JAX `jax.pmap` is jit + shard_map over
    `Mesh(devices, (axis_name,))`, and an input placed on any other mesh (another axis name,
    or a plain single-device array) makes the second call of brax's `training_epoch`
    recompile the whole epoch (seen with jax 0.10.2: a second full compile, as long as the
    first). Returns the names of the shims installed."""
    installed = []
    if not hasattr(jax, "device_put_replicated"):
        try:
            from brax.training.agents.ppo.train import _PMAP_AXIS_NAME as axis_name
        except Exception:  # noqa: BLE001
            axis_name = "i"

        def device_put_replicated(x, devices):
            devices = list(devices)
            mesh = jax.sharding.Mesh(devices, (axis_name,))
            sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec(axis_name))
            stack = lambda a: jnp.stack([jnp.asarray(a)] * len(devices))
            return jax.device_put(jax.tree.map(stack, x), sharding)

        jax.device_put_replicated = device_put_replicated
        installed.append("jax.device_put_replicated")
    return installed


# --- helpers -----------------------------------------------------------------------------
def card_name() -> str:
    d = jax.devices()[0]
    return getattr(d, "device_kind", None) or d.platform


def sanitize(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "device"


def memory() -> dict:
    try:
        stats = jax.devices()[0].memory_stats()
    except Exception:  # noqa: BLE001 - some backends raise instead of returning None
        stats = None
    if not stats:
        return {"peak_bytes_in_use": None, "bytes_in_use": None, "bytes_limit": None}
    return {k: stats.get(k) for k in ("peak_bytes_in_use", "bytes_in_use", "bytes_limit")}


def block(tree):
    return jax.block_until_ready(tree)


def versions() -> dict:
    out = {"python": platform.python_version(), "jax": jax.__version__}
    for name in ("jaxlib", "brax", "mujoco", "flax", "optax"):
        try:
            out[name] = __import__(name).__version__
        except Exception:  # noqa: BLE001
            out[name] = None
    try:
        from importlib.metadata import version
        out["mujoco-mjx"] = version("mujoco-mjx")
    except Exception:  # noqa: BLE001
        out["mujoco-mjx"] = None
    return out


def git_state() -> dict:
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, timeout=10).stdout.strip() or None
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, capture_output=True,
                               text=True, timeout=10).stdout.strip()
        return {"commit": head, "dirty": bool(dirty)}
    except Exception:  # noqa: BLE001
        return {"commit": None, "dirty": None}


def config_for(args, num_worlds: int):
    """The config of `args.task` (over `args.profile` where the namespace has one) with
    `args.overrides`, `num_worlds` worlds and `args.rollout_steps`-step rollouts."""
    overrides = {**args.overrides, "env.num_worlds": num_worlds,
                 "train.rollout_steps": args.rollout_steps}
    return load_config(args.task, overrides, getattr(args, "profile", None))


def guarded(fn, *a, **kw) -> dict:
    t0 = time.perf_counter()
    try:
        out = fn(*a, **kw)
        out["ok"] = True
    except Exception as err:  # noqa: BLE001 - record and go on with the other sections
        out = {"ok": False, "error": f"{type(err).__name__}: {err}"[:2000],
               "traceback": traceback.format_exc()[-4000:]}
        print(f"  FAILED: {out['error'][:300]}", flush=True)
    out["section_wall_s"] = round(time.perf_counter() - t0, 2)
    out["memory_after"] = memory()
    gc.collect()
    return out


# --- 1. raw env ceiling ------------------------------------------------------------------
def measure_raw(args, num_worlds: int) -> dict:
    cfg = config_for(args, num_worlds)
    t0 = time.perf_counter()
    env = make_env(cfg)
    make_env_s = time.perf_counter() - t0
    std = args.action_std if args.action_std is not None else math.exp(cfg.ppo.init_log_std)
    steps = args.steps

    def rollout(state, rng):
        def body(s, key):
            action = std * jax.random.normal(key, (num_worlds, env.action_size))
            s = jax.vmap(env.step)(s, action)
            return s, s.reward.mean()

        return jax.lax.scan(body, state, jax.random.split(rng, steps))

    reset = jax.jit(jax.vmap(env.reset))
    run = jax.jit(rollout, donate_argnums=0)
    state = block(reset(jax.random.split(jax.random.PRNGKey(0), num_worlds)))
    t0 = time.perf_counter()
    state, rewards = block(run(state, jax.random.PRNGKey(1)))
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    state, rewards = block(run(state, jax.random.PRNGKey(2)))
    run_s = time.perf_counter() - t0
    finite = bool(jnp.all(jnp.isfinite(rewards)))
    return {
        "steps": steps, "action_std": round(std, 4), "make_env_s": round(make_env_s, 2),
        "compile_plus_first_run_s": round(compile_s, 2), "run_s": round(run_s, 4),
        "steps_per_s": round(num_worlds * steps / run_s, 1),
        "ms_per_control_step": round(1e3 * run_s / steps, 3), "rewards_finite": finite,
    }


# --- 2. our trainer ----------------------------------------------------------------------
def timed(fn, *a, repeats: int = 1):
    """(first call incl. compile, mean of `repeats` further calls, last output), seconds."""
    t0 = time.perf_counter()
    out = block(fn(*a))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(repeats):
        out = block(fn(*a))
    return first, (time.perf_counter() - t0) / repeats, out


def measure_ours(args, num_worlds: int) -> dict:
    cfg = config_for(args, num_worlds)
    n = args.updates
    T = cfg.train.rollout_steps
    t_start = time.perf_counter()
    trainer = make_train(cfg)
    make_train_s = time.perf_counter() - t_start
    t0 = time.perf_counter()
    ts = block(jax.jit(trainer.init)(jax.random.PRNGKey(cfg.train.seed)))
    init_s = time.perf_counter() - t0
    run = jax.jit(trainer.run, static_argnums=1, donate_argnums=0)
    t0 = time.perf_counter()
    compiled = run.lower(ts, n).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    ts, metrics = block(compiled(ts))
    first_call_s = time.perf_counter() - t0
    time_to_first_update_s = time.perf_counter() - t_start
    t0 = time.perf_counter()
    ts, metrics = block(compiled(ts))
    run_s = time.perf_counter() - t0
    steps_per_update = num_worlds * T
    out = {
        "updates": n, "rollout_steps": T, "num_epochs": cfg.ppo.num_epochs,
        "num_minibatches": cfg.ppo.num_minibatches, "hidden_sizes": list(cfg.ppo.hidden_sizes),
        "make_train_s": round(make_train_s, 2), "init_s": round(init_s, 2),
        "compile_s": round(compile_s, 2), "first_call_s": round(first_call_s, 3),
        "time_to_first_update_s": round(time_to_first_update_s, 2),
        "run_s": round(run_s, 4), "s_per_update": round(run_s / n, 4),
        "steps_per_s": round(steps_per_update * n / run_s, 1),
        "metrics_finite": bool(all(jnp.all(jnp.isfinite(v)) for v in jax.tree.leaves(metrics))),
        "last_return": float(metrics["episode/return"][-1]),
    }
    del compiled, metrics
    gc.collect()

    # The split: rollout, advantages + batch, learn, each jitted alone.
    split = {}
    if args.no_split:
        return out
    try:
        rng = jax.random.PRNGKey(7)
        roll = jax.jit(trainer.rollout)
        c, r, (env_state, rollout, _) = timed(roll, ts, rng, repeats=args.repeats)
        split.update(rollout_compile_plus_first_s=round(c, 2), rollout_s=round(r, 4),
                     rollout_steps_per_s=round(steps_per_update / r, 1))
        adv = jax.jit(trainer.samples)
        c, a, batch = timed(adv, ts, env_state, rollout, repeats=args.repeats)
        split.update(advantages_compile_plus_first_s=round(c, 2), advantages_s=round(a, 4))
        del rollout, env_state
        learn = jax.jit(trainer.learn)
        c, l, _ = timed(learn, ts, batch, rng, repeats=args.repeats)
        split.update(learn_compile_plus_first_s=round(c, 2), learn_s=round(l, 4))
        parts = r + a + l
        split.update(parts_s=round(parts, 4), rollout_fraction=round(r / parts, 3),
                     learn_fraction=round(l / parts, 3),
                     parts_over_update=round(parts / (run_s / n), 3))
    except Exception as err:  # noqa: BLE001
        split["split_error"] = f"{type(err).__name__}: {err}"[:2000]
        print(f"  split FAILED: {split['split_error'][:300]}", flush=True)
    out.update(split)
    return out


# --- 3. brax's own PPO on our env --------------------------------------------------------
_BRAX_KEYS = ("episode_done", "episode_metrics", "time_out", "steps")


def make_brax_env(env):
    """Our env, vmapped by brax's VmapWrapper, with the info fields brax's PPO reads
    (`episode_done`, `episode_metrics`, `time_out`, and `steps` for its EvalWrapper). Our env
    resets itself and sets `info["truncation"]`; brax's Episode/AutoReset wrappers are not used.
    The added fields are stripped before our step (its reset merge needs the same info tree)."""
    from brax.envs.base import Wrapper
    from brax.envs.wrappers.training import VmapWrapper

    class BraxFields(Wrapper):
        def reset(self, rng):
            s = self.env.reset(rng)
            z = jnp.zeros_like(s.reward)
            return s.replace(info={**s.info, "episode_done": z, "time_out": z,
                                   "steps": s.info["step"].astype(jnp.float32),
                                   "episode_metrics": {"sum_reward": z, "length": z}})

        def step(self, state, action):
            info = state.info
            prev_done = info["episode_done"]
            em = info["episode_metrics"]
            inner = state.replace(info={k: v for k, v in info.items() if k not in _BRAX_KEYS})
            s = self.env.step(inner, action)
            em = {"sum_reward": em["sum_reward"] * (1 - prev_done) + s.reward,
                  "length": em["length"] * (1 - prev_done) + 1.0}
            return s.replace(info={**s.info, "episode_done": s.done,
                                   "time_out": s.info["truncation"],
                                   "steps": s.info["step"].astype(jnp.float32),
                                   "episode_metrics": em})

    return BraxFields(VmapWrapper(env))


def _largest_divisor_at_most(n: int, k: int) -> int:
    return max(d for d in range(1, min(n, k) + 1) if n % d == 0)


def measure_brax(args, num_worlds: int) -> dict:
    import flax.linen as linen
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo_train

    cfg = config_for(args, num_worlds)
    T = cfg.train.rollout_steps
    n = args.updates
    mb = _largest_divisor_at_most(num_worlds, cfg.ppo.num_minibatches)
    batch_size = num_worlds // mb
    sizes = tuple(cfg.ppo.hidden_sizes)
    activation = {"elu": linen.elu, "relu": linen.relu, "tanh": linen.tanh,
                  "swish": linen.swish}[cfg.ppo.activation]
    t0 = time.perf_counter()
    env = make_brax_env(make_env(cfg))
    make_env_s = time.perf_counter() - t0
    network_factory = functools.partial(
        ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=sizes,
        value_hidden_layer_sizes=sizes, activation=activation)
    if not args.brax_default_dist:
        network_factory = functools.partial(
            network_factory, distribution_type="normal", noise_std_type="log",
            init_noise_std=math.exp(cfg.ppo.init_log_std))
    steps_per_update = batch_size * mb * T
    num_timesteps = 2 * n * steps_per_update  # two epochs of n updates
    progress = []
    t_call = time.perf_counter()

    def progress_fn(step, metrics):
        progress.append({
            "t_s": round(time.perf_counter() - t_call, 3), "env_steps": int(step),
            **{k: float(v) for k, v in metrics.items()
               if k in ("training/sps", "training/walltime", "training/learning_rate",
                        "training/total_loss", "training/kl_mean")},
        })

    kwargs = dict(
        environment=env, num_timesteps=num_timesteps, max_devices_per_host=1, wrap_env=False,
        num_envs=num_worlds, episode_length=cfg.env.episode_length, unroll_length=T,
        batch_size=batch_size, num_minibatches=mb, num_updates_per_batch=cfg.ppo.num_epochs,
        learning_rate=cfg.ppo.learning_rate, entropy_cost=cfg.ppo.entropy_coef,
        discounting=cfg.ppo.gamma, gae_lambda=cfg.ppo.gae_lambda,
        clipping_epsilon=cfg.ppo.clip_epsilon, max_grad_norm=cfg.ppo.max_grad_norm,
        vf_loss_coefficient=cfg.ppo.value_loss_coef, normalize_observations=True,
        learning_rate_schedule="ADAPTIVE_KL", desired_kl=cfg.ppo.kl_target,
        bootstrap_on_timeout=True, network_factory=network_factory, seed=cfg.train.seed,
        num_evals=3, run_evals=False, num_eval_envs=min(num_worlds, 16),
        progress_fn=progress_fn)
    t_call = time.perf_counter()
    ppo_train.train(**kwargs)
    total_s = time.perf_counter() - t_call
    out = {
        "updates_per_epoch": n, "epochs": 2, "unroll_length": T, "num_minibatches": mb,
        "batch_size": batch_size, "num_updates_per_batch": cfg.ppo.num_epochs,
        "hidden_sizes": list(sizes), "num_timesteps": num_timesteps,
        "make_env_s": round(make_env_s, 2), "total_wall_s": round(total_s, 2),
        "progress": progress,
    }
    if len(progress) >= 2:
        first, last = progress[0], progress[-1]
        out["steps_per_s"] = round(last["training/sps"], 1)  # brax's own, epoch 2 (steady)
        epoch2_s = last["t_s"] - first["t_s"]
        out["steps_per_s_wall_after_first_epoch"] = round(
            (last["env_steps"] - first["env_steps"]) / epoch2_s, 1)
        out["first_epoch_sps_incl_compile"] = round(first["training/sps"], 1)
        out["time_to_first_epoch_end_s"] = first["t_s"]
        # compile estimate: first epoch's training time minus the steady epoch's
        epoch1 = first["training/walltime"]
        epoch_steady = last["training/walltime"] - first["training/walltime"]
        out["compile_estimate_s"] = round(epoch1 - epoch_steady, 2)
        out["setup_before_first_epoch_s"] = round(first["t_s"] - epoch1, 2)
    return out


# --- output ------------------------------------------------------------------------------
def _fmt(v, spec="{:,.0f}"):
    return "-" if v is None else spec.format(v)


def _get(row, section, key):
    sec = row.get(section) or {}
    return sec.get(key) if sec.get("ok") else None


def markdown(result: dict) -> str:
    lines = [
        f"# Benchmark: {result['card']} ({result['date']})", "",
        f"task `{result['task']}`, {result['steps']} raw steps, {result['updates']} updates, "
        f"rollout {result['rollout_steps']} steps, overrides `{result['overrides']}`; "
        f"jax {result['versions']['jax']}, brax {result['versions']['brax']}; "
        f"total {result.get('total_wall_s', '?')} s.", "",
        "| worlds | raw steps/s | ours steps/s | ours/raw | rollout steps/s | rollout ms | "
        "learn ms | rollout share | ours compile s | ours first update s | brax steps/s | "
        "brax/ours | brax compile s | peak GiB |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    notes = []
    for row in result["rows"]:
        raw, ours, brax = (_get(row, "raw", "steps_per_s"), _get(row, "ours", "steps_per_s"),
                           _get(row, "brax", "steps_per_s"))
        o = row.get("ours") or {}
        peak = None
        for s in SECTIONS:
            p = ((row.get(s) or {}).get("memory_after") or {}).get("peak_bytes_in_use")
            peak = p if p is not None and (peak is None or p > peak) else peak
        ms = lambda k: None if not o.get("ok") or o.get(k) is None else 1e3 * o[k]
        lines.append("| " + " | ".join([
            str(row["worlds"]), _fmt(raw), _fmt(ours),
            _fmt(ours / raw if ours and raw else None, "{:.2f}"),
            _fmt(o.get("rollout_steps_per_s") if o.get("ok") else None),
            _fmt(ms("rollout_s"), "{:.1f}"), _fmt(ms("learn_s"), "{:.1f}"),
            _fmt(o.get("rollout_fraction") if o.get("ok") else None, "{:.2f}"),
            _fmt(_get(row, "ours", "compile_s"), "{:.1f}"),
            _fmt(_get(row, "ours", "time_to_first_update_s"), "{:.1f}"),
            _fmt(brax), _fmt(brax / ours if brax and ours else None, "{:.2f}"),
            _fmt(_get(row, "brax", "compile_estimate_s"), "{:.1f}"),
            _fmt(peak / 2**30 if peak is not None else None, "{:.2f}"),
        ]) + " |")
        for s in SECTIONS:
            sec = row.get(s)
            if sec is None:
                continue
            if sec.get("skipped"):
                notes.append(f"- {row['worlds']} worlds, {s}: skipped ({sec['skipped']})")
            elif not sec.get("ok"):
                notes.append(f"- {row['worlds']} worlds, {s}: **error** `{sec.get('error', '')[:300]}`")
            elif sec.get("split_error"):
                notes.append(f"- {row['worlds']} worlds, ours split: **error** `{sec['split_error'][:300]}`")
    lines += ["", "raw: vmap(env.step) in lax.scan, random actions; ours: Trainer.run, "
              "env steps/s after compile; rollout/learn: rollout and learn jitted alone "
              "(per update); brax: brax PPO's training/sps of its second epoch (the first "
              "includes compile); compile: ours AOT compile of run, brax first-epoch time "
              "minus a steady epoch; peak: running peak of the process (null on CPU)."]
    if notes:
        lines += ["", "Notes:"] + notes
    if result.get("shims"):
        lines += ["", f"Shims installed for brax: {', '.join(result['shims'])}."]
    return "\n".join(lines) + "\n"


def output_paths(out_dir: Path, card: str, date: str) -> tuple[Path, Path]:
    stem = f"bench-{sanitize(card)}-{date}"
    k = 1
    while (out_dir / f"{stem}.json").exists() or (out_dir / f"{stem}.md").exists():
        k += 1
        stem = f"bench-{sanitize(card)}-{date}-{k}"
    return out_dir / f"{stem}.json", out_dir / f"{stem}.md"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--worlds", type=int, nargs="+", default=[100, 1024, 4096, 8192, 16384])
    p.add_argument("--steps", type=int, default=100, help="raw env: control steps per timed call")
    p.add_argument("--updates", type=int, default=3, help="ours: updates per timed run call; brax: per epoch")
    p.add_argument("--rollout-steps", type=int, default=32, help="train.rollout_steps / brax unroll_length")
    p.add_argument("--repeats", type=int, default=1, help="timed calls of the split parts (mean)")
    p.add_argument("--task", default="forward")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="config override applied through load_config, e.g. ppo.hidden_sizes=[16,16]")
    p.add_argument("--action-std", type=float, default=None,
                   help="raw env: std of the random actions (default exp(ppo.init_log_std))")
    p.add_argument("--sections", nargs="+", choices=SECTIONS, default=list(SECTIONS))
    p.add_argument("--skip-brax", action="store_true")
    p.add_argument("--brax-default-dist", action="store_true",
                   help="brax: keep make_ppo_networks' tanh-normal, scalar std (default: "
                        "normal with a log std at exp(ppo.init_log_std), like ours)")
    p.add_argument("--no-split", action="store_true",
                   help="ours: skip timing rollout / learn alone (saves their compiles)")
    p.add_argument("--compile-cache", type=Path, default=None, metavar="DIR",
                   help="JAX persistent compilation cache (a rerun then reports cached compile times)")
    p.add_argument("--max-seconds", type=float, default=540.0,
                   help="skip the remaining sections / world counts after this many seconds (0: no limit)")
    p.add_argument("--out-dir", type=Path, default=ROOT / "experiments" / "results")
    args = p.parse_args(argv)
    args.overrides = parse_overrides(args.overrides)
    sections = [s for s in args.sections if not (s == "brax" and args.skip_brax)]
    load_config(args.task, args.overrides)  # fail fast on a bad --set

    if args.compile_cache is not None:
        jax.config.update("jax_compilation_cache_dir", str(args.compile_cache))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    shims = install_jax_shims() if "brax" in sections else []
    card = card_name()
    date = datetime.date.today().isoformat()
    args.out_dir.mkdir(parents=True, exist_ok=True)
    json_path, md_path = output_paths(args.out_dir, card, date)
    result = {
        "card": card, "platform": jax.devices()[0].platform, "device_count": jax.device_count(),
        "date": date, "started": datetime.datetime.now().isoformat(timespec="seconds"),
        "argv": sys.argv[1:] if argv is None else argv, "task": args.task,
        "worlds": args.worlds, "steps": args.steps, "updates": args.updates,
        "rollout_steps": args.rollout_steps, "overrides": args.overrides,
        "sections": sections, "max_seconds": args.max_seconds, "shims": shims,
        "split": not args.no_split, "action_std": args.action_std,
        "compile_cache": None if args.compile_cache is None else str(args.compile_cache),
        "versions": versions(), "git": git_state(), "config": None, "rows": [],
    }
    try:
        cfg = config_for(args, args.worlds[0])
        result["config"] = {"env": dataclasses.asdict(cfg.env), "ppo": dataclasses.asdict(cfg.ppo)}
    except Exception as err:  # noqa: BLE001
        result["config"] = {"error": str(err)}

    def save():
        result["total_wall_s"] = round(time.perf_counter() - t_start, 1)
        json_path.write_text(json.dumps(result, indent=2) + "\n")
        md_path.write_text(markdown(result))

    t_start = time.perf_counter()
    print(f"bench on {card} ({jax.devices()[0].platform}), worlds {args.worlds}, sections "
          f"{sections} -> {json_path}", flush=True)
    measure = {"raw": measure_raw, "ours": measure_ours, "brax": measure_brax}
    for num_worlds in args.worlds:
        row = {"worlds": num_worlds}
        result["rows"].append(row)
        for section in sections:
            elapsed = time.perf_counter() - t_start
            if args.max_seconds and elapsed > args.max_seconds:
                row[section] = {"skipped": f"--max-seconds {args.max_seconds:g} exceeded "
                                           f"({elapsed:.0f} s)"}
                print(f"[{num_worlds} worlds] {section}: skipped (max seconds)", flush=True)
                continue
            print(f"[{num_worlds} worlds] {section} ...", flush=True)
            row[section] = guarded(measure[section], args, num_worlds)
            sec = row[section]
            if sec.get("ok"):
                print(f"  {sec.get('steps_per_s', '-')} steps/s ({sec['section_wall_s']} s)", flush=True)
            save()
        r, o, b = (_get(row, "raw", "steps_per_s"), _get(row, "ours", "steps_per_s"),
                   _get(row, "brax", "steps_per_s"))
        row["ours_over_raw"] = round(o / r, 3) if o and r else None
        row["brax_over_ours"] = round(b / o, 3) if b and o else None
        save()
        jax.clear_caches()
        gc.collect()
    save()
    print(f"wrote {json_path} and {md_path}", flush=True)
    print()
    print(markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
