"""The shipped policies (policies/<task>.msgpack) load, and still walk: a few short episodes at
full randomisation in native MuJoCo (fast on a CPU), so that a change to the env, the
observation or the networks that breaks them fails here instead of in a user's hands."""

from pathlib import Path

import numpy as np
import pytest

from a1_brax import checkpoint, evaluation, native

POLICY_DIR = Path(__file__).resolve().parents[1] / "policies"
SHIPPED = sorted(POLICY_DIR.glob("*.msgpack"))
STEPS = 150  # 1.5 s of control at 100 Hz
OMNI_TASKS = ("forward", "turn_cw")  # an omni policy is checked on these paper commands
CASES = [(p, None) for p in SHIPPED if p.stem != "omni"] + [
    (p, task) for p in SHIPPED if p.stem == "omni" for task in OMNI_TASKS]


def test_a_policy_is_shipped():
    assert SHIPPED, f"no policies under {POLICY_DIR}"


@pytest.mark.parametrize("path,task", CASES, ids=lambda c: getattr(c, "stem", c))
def test_shipped_policy_walks(path, task):
    cfg, env, policy, update = evaluation.load_for_eval(path, task, {"env.episode_length": STEPS})
    saved_task = checkpoint.load_policy(path)[0].task.name
    assert saved_task == path.stem, f"{path.name} holds a policy for task {saved_task}"
    assert update > 0
    episodes = native.rollout_episodes(env, policy, 4, seed=0)
    assert np.all(episodes["steps"] <= STEPS)
    assert episodes["fell"].sum() <= 1, f"{path.stem}: {episodes['fell']} fell within {STEPS} steps"
    desired = np.abs(episodes["command"]) if cfg.task.kind == "speed" else abs(cfg.task.desired_speed)
    tracked = episodes["mean_tracked_velocity"] / desired
    assert np.mean(tracked) > 0.5, f"{path.stem}: tracked velocity / desired = {tracked}"


def test_a_mirrored_turn_turns_the_other_way():
    """The shipped turn_cw policy's mirror image (eval --mirror) turns counterclockwise."""
    cfg, env, policy, _ = evaluation.load_for_eval(POLICY_DIR / "turn_cw.msgpack", "turn_ccw",
                                                   {"env.episode_length": STEPS}, mirror=True)
    assert cfg.task.direction == 1.0
    episodes = native.rollout_episodes(env, policy, 4, seed=0)
    assert episodes["fell"].sum() <= 1
    assert np.mean(episodes["mean_tracked_velocity"]) > 0.5 * cfg.task.desired_speed
