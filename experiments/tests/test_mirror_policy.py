"""experiments/mirror_policy.py: a turn_ccw policy file mirrored into a turn_cw one that acts as
`--mirror` acts, with the same normaliser and update."""

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from a1_brax import checkpoint, evaluation, networks as nets
from a1_brax.config import load_config
from a1_brax.env import make_env

SCRIPT = Path(__file__).resolve().parents[1] / "mirror_policy.py"
spec = importlib.util.spec_from_file_location("mirror_policy", SCRIPT)
mirror_policy = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mirror_policy)

SMALL = {"ppo.hidden_sizes": [16, 16], "env.episode_length": 20}


def test_a_mirrored_turn_ccw_file_is_a_turn_cw_policy_acting_as_its_mirror(tmp_path):
    cfg = load_config("turn_ccw", SMALL)
    env = make_env(cfg)
    networks = nets.make_networks(12, cfg.ppo)
    params = nets.init_params(jax.random.PRNGKey(3), networks, env.observation_size, cfg.ppo)
    mean, std = env.obs_normalizer()
    source, target = tmp_path / "turn_ccw.msgpack", tmp_path / "turn_cw.msgpack"
    checkpoint.save_policy(source, cfg, params, nets.Normalizer(mean=mean, std=std), update=11)

    assert mirror_policy.main([str(source), str(target)]) == 0
    mirrored_cfg, _, normalizer, update = checkpoint.load_policy(target)
    assert (mirrored_cfg.task.name, mirrored_cfg.task.direction, update) == ("turn_cw", -1.0, 11)
    np.testing.assert_array_equal(np.asarray(normalizer.mean), np.asarray(mean))

    _, env_cw, plain, _ = evaluation.load_for_eval(target, "turn_cw", SMALL)
    _, _, wrapped, _ = evaluation.load_for_eval(source, "turn_cw", SMALL, mirror=True)
    obs = jax.vmap(env_cw.reset)(jax.random.split(jax.random.PRNGKey(0), 8)).obs
    got, _ = plain(obs, jax.random.PRNGKey(0))
    want, _ = wrapped(obs, jax.random.PRNGKey(0))
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-4, atol=1e-5)
