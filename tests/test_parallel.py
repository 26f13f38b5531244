"""Data-parallel training (train.devices): 4 devices equal 1, replicas agree, checkpoints resume.

The pytest process has JAX initialised with one CPU device, so the checks run in a fresh
process with four host CPU devices (tests/parallel_worker.py says what it checks).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

WORKER = Path(__file__).with_name("parallel_worker.py")


@pytest.mark.slow
def test_four_devices_equal_one_and_resume_exactly():
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    env["JAX_PLATFORMS"] = "cpu"
    proc = subprocess.run([sys.executable, str(WORKER)], env=env, capture_output=True, text=True,
                          timeout=600, cwd=WORKER.parent.parent)
    assert proc.returncode == 0, f"stdout:\n{proc.stdout[-4000:]}\nstderr:\n{proc.stderr[-8000:]}"
    timings = json.loads(proc.stdout.strip().splitlines()[-1])
    assert {"devices4_s", "devices1_s", "checkpoint_s"} <= set(timings)


@pytest.mark.parametrize("steps, worlds, minibatches", [(8, 12, 4), (6, 8, 4), (5, 12, 3)])
def test_minibatch_partition_does_not_depend_on_the_device_count(steps, worlds, minibatches):
    """Minibatch b of one device equals the union of D devices' shards of minibatch b, for every
    D the worlds allow (groups of g = M / gcd(M, T) worlds: g = 1, 2, 3 above); an epoch's
    minibatches partition the batch."""
    import math

    import jax
    import numpy as np

    from a1_brax.mesh import minibatch_indices

    indices = jax.jit(minibatch_indices, static_argnums=(1, 2, 3))
    key = jax.random.PRNGKey(3)
    g = minibatches // math.gcd(minibatches, steps)

    def global_sets(devices):
        local = worlds // devices
        sets = [set() for _ in range(minibatches)]
        for d in range(devices):
            idx = np.asarray(indices(key, steps, local, minibatches, d * local))
            assert idx.shape == (minibatches, steps * local // minibatches)
            for b in range(minibatches):
                t, w = np.divmod(idx[b], local)
                sets[b] |= set(zip(t.tolist(), (d * local + w).tolist()))
        return sets

    one = global_sets(1)
    assert sorted(s for mb in one for s in mb) == [(t, w) for t in range(steps) for w in range(worlds)]
    assert all(len(mb) == steps * worlds // minibatches for mb in one)
    for devices in range(2, worlds + 1):
        if worlds % devices == 0 and (worlds // devices) % g == 0:
            assert global_sets(devices) == one, devices
