"""Helper of test_parallel.py (not a test module): data-parallel training on 4 host CPU devices.

Run in a fresh process with `XLA_FLAGS=--xla_force_host_platform_device_count=4` and
`JAX_PLATFORMS=cpu` (the pytest process has JAX initialised with one device already). Checks, in
one process so that the four compiles (init and run, 1 and 4 devices) are shared:
  - train.devices is validated (too many devices, worlds or minibatches not divisible);
  - the env state is split over the 4 devices, the rest replicated;
  - 2 updates on 4 devices equal 2 updates on 1 device (train.devices=1) in parameters, optimiser
    state, env state and metrics, and the replicated leaves are identical on every device;
  - a checkpoint saved under 4 devices restores with the template's shardings and resumes
    exactly, and restores into a 1-device template and resumes to the same result.
Exits non-zero (an AssertionError) on any failure; prints one JSON line of timings on success.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np
from jax.sharding import PartitionSpec

from a1_brax import checkpoint
from a1_brax.mesh import WORLD_AXIS
from a1_brax.trainer import make_train
from a1_brax.config import ConfigError, load_config

DEVICES = 4
TINY = {
    "env.num_worlds": 8, "train.rollout_steps": 8, "train.num_updates": 2,
    "train.updates_per_call": 1, "train.checkpoint_every": 1, "ppo.hidden_sizes": [16, 16],
    "ppo.num_minibatches": 2, "ppo.num_epochs": 2,
}
RTOL, ATOL = 1e-5, 1e-6


def close(a, b, what: str, rtol: float = RTOL, atol: float = ATOL) -> None:
    flat_a = jax.tree_util.tree_leaves_with_path(a)
    flat_b = jax.tree.leaves(b)
    assert len(flat_a) == len(flat_b), what
    for (path, x), y in zip(flat_a, flat_b):
        x, y = np.asarray(x), np.asarray(y)
        if x.dtype.kind in "fc":
            np.testing.assert_allclose(x, y, rtol=rtol, atol=atol,
                                       err_msg=f"{what}{jax.tree_util.keystr(path)}")
        else:
            np.testing.assert_array_equal(x, y, err_msg=f"{what}{jax.tree_util.keystr(path)}")


def same(a, b, what: str) -> None:
    for (path, x), y in zip(jax.tree_util.tree_leaves_with_path(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y),
                                      err_msg=f"{what}{jax.tree_util.keystr(path)}")


def check_layout(ts, devices: int) -> None:
    """Env state split on its world axis over `devices`; everything else replicated, with
    bitwise identical copies on every device. (Empty env leaves, MJX's unused (N, 0) fields,
    come out replicated: XLA folds them to constants; they hold nothing.)"""
    for leaf in jax.tree.leaves(ts.env_state):
        if leaf.size == 0:
            continue
        assert len(leaf.sharding.device_set) == devices, leaf.sharding
        assert leaf.sharding.spec == PartitionSpec(WORLD_AXIS), leaf.sharding
        assert {s.data.shape[0] for s in leaf.addressable_shards} == {TINY["env.num_worlds"] // devices}
    for part in (ts.params, ts.opt_state, ts.normalizer, ts.rng, ts.update):
        for path, leaf in jax.tree_util.tree_leaves_with_path(part):
            assert leaf.sharding.is_fully_replicated and len(leaf.sharding.device_set) == devices
            shards = [np.asarray(s.data) for s in leaf.addressable_shards]
            assert len(shards) == devices
            for s in shards[1:]:
                np.testing.assert_array_equal(s, shards[0], err_msg=f"replica of {jax.tree_util.keystr(path)}")


def main() -> int:
    assert jax.device_count() == DEVICES, jax.devices()
    timings = {}
    # --- validation (no compiles: make_train checks before it builds the env) ---
    for override, key in [({"train.devices": 5}, "train.devices"), ({"train.devices": -1}, "train.devices"),
                          ({"train.devices": 3}, "env.num_worlds"),
                          ({"train.devices": 4, "ppo.num_minibatches": 32}, "ppo.num_minibatches")]:
        try:
            make_train(load_config("forward", {**TINY, **override}))
        except ConfigError as err:
            assert f"'{key}'" in str(err), (override, str(err))
        else:
            raise AssertionError(f"{override} was accepted")

    cfg4 = load_config("forward", {**TINY, "train.devices": DEVICES})
    cfg1 = load_config("forward", {**TINY, "train.devices": 1})
    t4, t1 = make_train(cfg4), make_train(cfg1)
    assert t4.num_devices == DEVICES and t1.num_devices == 1 and t1.mesh is None
    assert make_train(load_config("forward", TINY)).num_devices == DEVICES  # 0: all
    init4, run4 = jax.jit(t4.init), jax.jit(t4.run, static_argnums=1)
    init1, run1 = jax.jit(t1.init), jax.jit(t1.run, static_argnums=1)
    key = jax.random.PRNGKey(0)

    t0 = time.time()
    a0 = init4(key)
    check_layout(a0, DEVICES)
    a1, ma1 = run4(a0, 1)
    a2, ma2 = run4(a1, 1)
    jax.block_until_ready(a2)
    timings["devices4_s"] = round(time.time() - t0, 1)
    check_layout(a2, DEVICES)

    t0 = time.time()
    b0 = t1.place(init1(key))  # committed, as a restored state is: one compile of run1
    close(a0, b0, "init ")  # the same worlds, laid out differently
    b1, mb1 = run1(b0, 1)
    b2, mb2 = run1(b1, 1)
    jax.block_until_ready(b2)
    timings["devices1_s"] = round(time.time() - t0, 1)

    # --- 4 devices == 1 device ---
    close(a1.params, b1.params, "params after 1 update ")
    close(a2.params, b2.params, "params after 2 updates ")
    close(a2.opt_state, b2.opt_state, "optimiser state ")
    close(a2.env_state.obs, b2.env_state.obs, "env obs ", rtol=1e-4, atol=1e-5)
    same(a2.rng, b2.rng, "rng ")
    assert int(a2.update) == int(b2.update) == 2
    for m4, m1 in ((ma1, mb1), (ma2, mb2)):
        assert set(m4) == set(m1)
        for k in m4:
            np.testing.assert_allclose(np.asarray(m4[k]), np.asarray(m1[k]), rtol=1e-4, atol=1e-5, err_msg=k)
    assert float(ma1["episode/count"][0]) == float(mb1["episode/count"][0])

    # --- checkpoint under 4 devices: save, restore into a sharded template, resume ---
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        manager = checkpoint.CheckpointManager(Path(tmp), keep=2)
        manager.save(a1, cfg4)
        template = init4(jax.random.PRNGKey(123))
        restored = manager.restore_latest(template)
        for leaf, ref in zip(jax.tree.leaves(restored), jax.tree.leaves(template)):
            assert leaf.sharding.is_equivalent_to(ref.sharding, leaf.ndim), (leaf.sharding, ref.sharding)
        check_layout(restored, DEVICES)
        same(restored, a1, "restored ")
        r2, _ = run4(restored, 1)
        same(r2.params, a2.params, "resumed params ")
        same(r2.opt_state, a2.opt_state, "resumed optimiser state ")
        same(r2.env_state, a2.env_state, "resumed env state ")
        # The same checkpoint resumed on one device: a 4-device run continued on 1.
        restored1 = t1.place(manager.restore_latest(t1.place(init1(jax.random.PRNGKey(123)))))
        r2_1, _ = run1(restored1, 1)
        close(r2_1.params, a2.params, "resumed on 1 device, params ")
    # A state built on one device, placed on the mesh, continues there (place()).
    placed = t4.place(b1)
    for leaf, ref in zip(jax.tree.leaves(placed), jax.tree.leaves(a1)):
        assert leaf.sharding == ref.sharding, (leaf.shape, leaf.sharding, ref.sharding)
    p2, _ = run4(placed, 1)
    check_layout(p2, DEVICES)
    close(p2.params, a2.params, "placed params ")
    timings["checkpoint_s"] = round(time.time() - t0, 1)
    # Four compiles in all: init and run, 1 and 4 devices (no layout change recompiles run).
    if hasattr(run4, "_cache_size"):  # a private jax API: checked where it exists
        timings["compiles"] = [f._cache_size() for f in (init4, run4, init1, run1)]
        assert timings["compiles"] == [1, 1, 1, 1], timings
    print(json.dumps(timings))
    return 0


if __name__ == "__main__":
    sys.exit(main())
