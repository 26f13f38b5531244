"""Where one update's time goes beyond the raw env: its parts, each jitted and timed
alone on one device, so that the trainer's gap to the raw ceiling splits into causes.

    python experiments/update_parts.py --worlds 4096 --rollout-steps 32 --repeats 5 \
        --out runs/update_parts.json

Rollout variants, `--rollout-steps` steps of all worlds in one `lax.scan`, the policy at its
initial parameters (the same actions bench.py's raw section draws, `exp(ppo.init_log_std)`
around the actor's near-zero mean):
  raw             Gaussian actions, `vmap(env.step)` (bench.py's raw section);
  policy          actions from the actor (normalised obs, MLP, noise, log-prob), nothing kept;
  policy_store    ... and each step's transition stacked by the scan, final_obs included;
  policy_store_nofinal   ... the same without final_obs;
  full            ... and the step metrics summed each step, one sum a metric: what
                  `Trainer.rollout` does but the critic's batched call after the scan;
  full_stacked    ... the metrics stacked into one (metrics, N) array and summed in one call;
  full_packed     ... and the transition packed into one (N, 2 obs + 2 actions + 4) array a step;
  full_carry      `full` with each metric added into a per-world (N,) sum carried by the scan
                  (elementwise adds XLA can fuse into the step), reduced once after it;
  lean            `full_carry` storing only obs, action, reward, done, truncation and final_obs,
                  the actor's mean and log-prob and the critic's values recomputed after the
                  scan in one batched call each (what PPO needs, from fewer stored arrays);
  final_value     `full_carry` storing the critic's value of final_obs, (N,) a step from a
                  per-step critic call, instead of final_obs itself (N, obs): all GAE needs of it;
  trainer         `Trainer.rollout` itself (the critic's values of all T x N included).
Then `Trainer.samples` (critic values, GAE) and `Trainer.learn` (the PPO epochs) under each
`--precisions`: "default" is what training uses (TF32 on an H100/H200), "float32" and
"tensorfloat32" are `jax.default_matmul_precision`'s, "bf16-networks" the networks computing in
bfloat16 on the same float32 parameters (`ppo.network_dtype = "bfloat16"`). JAX's own "bfloat16"
precision names the default algorithm, not a bfloat16 computation (on an H200 it gave the
default's numbers and time), so it is not offered. Each row: compile + first call, and the
mean of `--repeats` further calls, seconds. The JSON is rewritten after every row.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp

from a1_brax import networks as nets
from a1_brax.config import parse_overrides
from a1_brax.trainer import make_train
from bench import block, card_name, config_for, git_state, memory, timed, versions  # experiments/bench.py


def with_bf16_networks(trainer):
    """The same trainer whose actor and critic compute in bfloat16 (`ppo.network_dtype`)."""
    ppo = dataclasses.replace(trainer.cfg.ppo, network_dtype="bfloat16")
    return dataclasses.replace(trainer, networks=nets.make_networks(trainer.env.action_size, ppo))


ROLLOUTS = ("raw", "policy", "policy_store", "policy_store_nofinal", "full", "full_stacked",
            "full_packed", "full_carry", "lean", "final_value", "trainer")
CARRIED = ("full_carry", "lean", "final_value")  # metrics summed per world in the scan's carry


def make_rollout(trainer, variant: str):
    """`rollout(ts, rng)` of one variant (see the module docstring)."""
    if variant == "trainer":
        return trainer.rollout
    env, networks = trainer.env, trainer.networks
    step_fn = jax.vmap(env.step)
    std = jnp.exp(trainer.cfg.ppo.init_log_std)

    def rollout(ts, rng):
        def one_step(carry, key):
            env_state, metric_sums = carry
            obs = env_state.obs
            if variant == "raw":
                action = std * jax.random.normal(key, (obs.shape[0], env.action_size))
            else:
                policy = nets.make_policy(networks, ts.normalizer, ts.params, deterministic=False)
                action, extras = policy(obs, key)
                log_prob, mean = extras["log_prob"], extras["mean"]
            s = step_fn(env_state, action)
            out = {"reward_mean": s.reward.mean()}
            if variant == "lean":
                out.update(obs=obs, action=action, reward=s.reward, done=s.done,
                           truncation=s.info["truncation"], final_obs=s.info["final_obs"])
            if variant == "final_value":
                out.update(obs=obs, action=action, log_prob=log_prob, mean=mean, reward=s.reward,
                           done=s.done, truncation=s.info["truncation"],
                           final_value=nets.value(networks, ts.normalizer, ts.params, s.info["final_obs"]))
            if variant in ("policy_store", "policy_store_nofinal", "full", "full_stacked", "full_carry"):
                out.update(obs=obs, action=action, log_prob=log_prob, mean=mean, reward=s.reward,
                           done=s.done, truncation=s.info["truncation"])
                if variant != "policy_store_nofinal":
                    out["final_obs"] = s.info["final_obs"]
            if variant == "full":
                out["metrics"] = jax.tree.map(jnp.sum, s.metrics)
            if variant == "full_packed":
                out["packed"] = jnp.concatenate(
                    [obs, action, log_prob[:, None], mean, s.reward[:, None], s.done[:, None],
                     s.info["truncation"][:, None], s.info["final_obs"]], axis=1)
            if variant in ("full_stacked", "full_packed"):
                out["metrics"] = jnp.sum(jnp.stack([s.metrics[k] for k in sorted(s.metrics)]), axis=1)
            if variant in CARRIED:
                metric_sums = jax.tree.map(jnp.add, metric_sums, s.metrics)
            if variant == "policy":
                out["log_prob_mean"] = log_prob.mean()
            return (s, metric_sums), out

        keys = jax.random.split(rng, trainer.cfg.train.rollout_steps)
        zeros = jax.tree.map(jnp.zeros_like, ts.env_state.metrics)
        (env_state, metric_sums), out = jax.lax.scan(one_step, (ts.env_state, zeros), keys)
        if variant in CARRIED:
            out["metrics"] = jax.tree.map(jnp.sum, metric_sums)
        if variant == "lean":
            mean, log_std = nets.action_distribution(networks, ts.normalizer, ts.params, out["obs"])
            out.update(mean=mean, log_prob=nets.gaussian_log_prob(out["action"], mean, log_std),
                       value=nets.value(networks, ts.normalizer, ts.params, out["obs"]))
        return env_state, out

    return rollout


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="forward")
    p.add_argument("--worlds", type=int, default=4096)
    p.add_argument("--rollout-steps", type=int, default=32)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--rollouts", nargs="+", default=list(ROLLOUTS), choices=ROLLOUTS)
    p.add_argument("--precisions", nargs="+", default=["default", "float32", "bf16-networks"],
                   choices=["default", "float32", "tensorfloat32", "bf16-networks"])
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    args.overrides = parse_overrides(args.overrides)

    cfg = config_for(args, args.worlds)
    trainer = make_train(cfg)
    ts = block(jax.jit(trainer.init)(jax.random.PRNGKey(0)))
    steps = args.worlds * cfg.train.rollout_steps
    result = {"card": card_name(), "versions": versions(), "git": git_state(), "task": args.task,
              "worlds": args.worlds, "rollout_steps": cfg.train.rollout_steps,
              "repeats": args.repeats, "overrides": args.overrides,
              "num_epochs": cfg.ppo.num_epochs, "num_minibatches": cfg.ppo.num_minibatches,
              "hidden_sizes": list(cfg.ppo.hidden_sizes), "rows": []}

    def record(name, first, mean, **extra):
        row = {"part": name, "compile_plus_first_s": round(first, 3), "s": round(mean, 5), **extra}
        result["rows"].append(row)
        result["memory"] = memory()
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1))
        print(f"{name:<28} {1e3 * mean:9.2f} ms  (compile + first {first:6.1f} s) "
              + " ".join(f"{k}={v}" for k, v in extra.items()), flush=True)

    rng = jax.random.PRNGKey(1)
    kept = None
    for variant in args.rollouts:
        fn = jax.jit(make_rollout(trainer, variant))
        first, mean, out = timed(fn, ts, rng, repeats=args.repeats)
        sums = out[2] if variant == "trainer" else out[1].get("metrics")
        extra = {} if sums is None else {  # the same number for full, full_stacked and trainer
            "metrics_total": round(float(sum(jnp.sum(x) for x in jax.tree.leaves(sums))), 3)}
        record(f"rollout/{variant}", first, mean, steps_per_s=round(steps / mean),
               ms_per_step=round(1e3 * mean / cfg.train.rollout_steps, 4), **extra)
        if variant == "trainer":
            kept = out
        del out, fn

    if kept is None:
        kept = block(jax.jit(trainer.rollout)(ts, rng))
    env_state, rollout, _ = kept
    first, mean, batch = timed(jax.jit(trainer.samples), ts, env_state, rollout, repeats=args.repeats)
    record("batch (critic values, GAE)", first, mean)
    for precision in args.precisions:
        named = precision not in ("default", "bf16-networks")
        learner = with_bf16_networks(trainer) if precision == "bf16-networks" else trainer
        with jax.default_matmul_precision(precision if named else None):
            learn = jax.jit(learner.learn)
            first, mean, (_, _, metrics) = timed(learn, ts, batch, rng, repeats=args.repeats)
        record(f"learn/{precision}", first, mean,
               kl=round(float(metrics["ppo/kl"]), 6),
               value_loss=round(float(metrics["loss/value"]), 6))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
