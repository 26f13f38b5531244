"""The KL-adaptive learning rate inside one update. Eq. (1) acts before every minibatch step, so
the rate a run logs (`ppo/learning_rate`: the one left after the update's last step) is not the
rate its steps used. This replays one update of a saved run, step by step.

    python experiments/lr_within_update.py RUN_DIR [--step N] [--variant "ppo.kl_target=0.02" ...] [--out FILE.md]

It restores RUN_DIR's checkpoint (the latest, or `--step`), rolls out one update at the run's
k_c, and runs the PPO epochs (`Trainer.epochs`) on that one batch: once with the run's config,
then once for each `--variant` (comma-separated `key=value` overrides of that config, e.g.
`ppo.num_epochs=2,ppo.kl_target=0.02`, or `ppo.adam_moments=reset`: from zeroed Adam moments;
ones that keep the parameter and optimiser shapes).
For each it prints, per minibatch step, the KL the rule saw and the LR that step used, then
the mean LR used, the LR left after the update and the KL of the updated policy to the
rollout's over the whole batch. Markdown on stdout, and in `--out` with a JSON beside it.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from a1_brax import checkpoint, losses
from a1_brax import networks as nets
from a1_brax.config import parse_overrides, with_overrides
from a1_brax.trainer import learning_rate, make_train


def parse_variant(text: str) -> dict[str, str]:
    """"a=1,b=2" -> {"a": "1", "b": "2"} (a list value such as [512,512] is not supported)."""
    return parse_overrides([part for part in text.split(",") if part.strip()])


def replay(trainer, ts, batch, rng) -> dict:
    """One update's epochs on `batch`: per-step KL and LR used, `(num_epochs * num_minibatches,)`,
    the LR left after it and the whole batch's KL of the updated policy to the rollout's."""
    params, opt_state, per_step = jax.jit(trainer.epochs)(ts, batch, rng)
    mean, log_std = nets.action_distribution(trainer.networks, ts.normalizer, params, batch.obs)
    kl_after = jnp.mean(losses.diagonal_gaussian_kl(batch.old_mean, ts.params["log_std"], mean, log_std))
    return {"kl": np.asarray(per_step["ppo/kl"]).ravel().tolist(),
            "lr_used": np.asarray(per_step["ppo/learning_rate_used"]).ravel().tolist(),
            "lr_after": float(learning_rate(opt_state)), "kl_after_update": float(kl_after)}


def markdown(run_dir: Path, update: int, k_c: float, lr_before: float, results: dict, cfgs: dict) -> str:
    lines = [f"`{run_dir}` at update {update} (k_c {k_c:.2f}); LR in the checkpoint (left by the "
             f"last update) {lr_before:.2e}", "",
             "| variant | steps | KL target | mean LR used | max LR used | LR left after | steps with KL > 2 x target | mean KL seen | KL after the update |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        kl, lr, target = np.array(r["kl"]), np.array(r["lr_used"]), cfgs[name].ppo.kl_target
        lines.append(f"| {name} | {kl.size} | {target} | {lr.mean():.2e} | {lr.max():.2e} | {r['lr_after']:.2e} "
                     f"| {np.mean(kl > 2 * target):.0%} | {kl.mean():.4f} | {r['kl_after_update']:.4f} |")
    for name, r in results.items():
        lines += ["", f"{name}, step by step:", "", "| step | KL seen | LR used |", "|---|---|---|"]
        lines += [f"| {i + 1} | {k:.4f} | {lr:.2e} |" for i, (k, lr) in enumerate(zip(r["kl"], r["lr_used"]))]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--step", type=int, default=None, help="checkpoint to restore (default: the latest)")
    parser.add_argument("--variant", action="append", default=[], metavar="KEY=VALUE[,KEY=VALUE]")
    parser.add_argument("--seed", type=int, default=0, help="of the replayed rollout and minibatch order")
    parser.add_argument("--out", type=Path, default=None, help="Markdown file (a .json beside it)")
    args = parser.parse_args(argv)

    cfg = checkpoint.read_config(args.run_dir)
    cfgs = {"run's config": cfg} | {v: with_overrides(cfg, parse_variant(v)) for v in args.variant}
    trainer = make_train(cfg)
    template = jax.jit(trainer.init)(jax.random.PRNGKey(cfg.train.seed))
    manager = checkpoint.CheckpointManager(args.run_dir, keep=cfg.train.keep_checkpoints)
    ts = (manager.restore_latest(template) if args.step is None
          else manager.restore_step(args.step, template))
    k_roll, k_learn = jax.random.split(jax.random.PRNGKey(args.seed))
    t0 = time.time()
    at_k_c, k_c = trainer.at_curriculum(ts)  # as an update starts
    env_state, rollout, _ = jax.jit(trainer.rollout)(at_k_c, k_roll)
    batch = jax.jit(trainer.samples)(ts, env_state, rollout)
    print(f"rollout of {cfg.env.num_worlds} worlds x {cfg.train.rollout_steps} steps: {time.time() - t0:.0f} s", flush=True)
    results = {}
    for name, variant_cfg in cfgs.items():
        t0 = time.time()
        variant = trainer if variant_cfg is cfg else make_train(variant_cfg)  # the run's: built above
        results[name] = replay(variant, ts, batch, k_learn)
        print(f"{name}: {time.time() - t0:.0f} s", flush=True)
    text = markdown(args.run_dir, int(ts.update), float(k_c), float(learning_rate(ts.opt_state)), results, cfgs)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        args.out.with_suffix(".json").write_text(json.dumps(
            {"run_dir": str(args.run_dir), "update": int(ts.update), "k_c": float(k_c), "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
