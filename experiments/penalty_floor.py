"""What the penalties cost a robot that only stands (zero action: the standing pose as the PD
target) at k_c = 1, beside what they cost the shipped walking policies: the floor under the
penalty per step that Table 3's returns leave room for (docs/RESULTS.md, "What we learned").

    python experiments/penalty_floor.py --out experiments/results/penalty-floor/penalty_floor

Standing runs 64 worlds for 500 control steps (5 s) at full randomisation without pushes (a
pushed robot that only stands falls within about 300 steps: push_survival.py), in MJX. The
walking rows are read from the shipped policies' Table 3 evaluations (`--walking` JSON files).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp

from a1_brax import evaluation
from a1_brax import load_config, make_env, rewards

RESULTS = Path(__file__).resolve().parent / "results"
WALKING = [RESULTS / f"table3/{task}/eval/{task}.json"
           for task in ("forward", "backward", "turn_cw", "turn_ccw")]
NO_PUSHES = {"randomization.push_force_prob": "0.0", "randomization.push_torque_prob": "0.0"}


def standing_terms(worlds: int, steps: int) -> dict:
    """Mean reward per step of each term for the zero-action policy (forward's config)."""
    env = make_env(load_config("forward", {**NO_PUSHES, "env.episode_length": str(steps)}))
    stand = lambda obs, rng: (jnp.zeros((obs.shape[0], env.action_size)), {})
    episodes = evaluation.rollout_episodes(env, stand, worlds, seed=0)
    row = evaluation.summarize(env.cfg, episodes, "mjx")
    return {"worlds": worlds, "steps": steps, "falls": row["falls"], "mean_steps": row["steps"]["mean"],
            "reward_terms_per_step": row["reward_terms_per_step"]}


def penalty(terms: dict) -> float:
    return sum(v for k, v in terms.items() if k != "velocity")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=64)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--walking", type=Path, nargs="*", default=WALKING)
    parser.add_argument("--out", type=Path, default=None, help="writes <out>.json and <out>.md")
    args = parser.parse_args()
    rows = [{"policy": "standing (zero action), no pushes", **standing_terms(args.worlds, args.steps)}]
    for path in args.walking:
        result = json.loads(path.read_text())
        mjx = next(r for r in result["rows"] if r["engine"] == "mjx")
        rows.append({"policy": f"{result['task']} (update {result['update']}), MJX",
                     "reward_terms_per_step": mjx["reward_terms_per_step"], "source": str(path.relative_to(RESULTS.parent.parent))})
    header = "| policy | " + " | ".join(rewards.TERMS) + " | all penalties |"
    lines = [header, "|" + "---|" * (len(rewards.TERMS) + 2)]
    for row in rows:
        terms = row["reward_terms_per_step"]
        lines.append(f"| {row['policy']} | " + " | ".join(f"{terms[k]:+.3f}" for k in rewards.TERMS)
                     + f" | {penalty(terms):+.3f} |")
    table = "\n".join(lines)
    print(table)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_suffix(".json").write_text(
            json.dumps({"device": str(jax.devices()[0]), "rows": rows}, indent=2) + "\n")
        args.out.with_suffix(".md").write_text(table + "\n")


if __name__ == "__main__":
    main()
