"""The device mesh of data-parallel training (`train.devices`; trainer.py uses it).

The worlds are split over a 1-D mesh of axis `WORLD_AXIS`; `shard_map` runs one device's part,
`minibatch_indices` orders the samples the same way for any number of devices, and `make_mesh`
checks `train.devices` against the machine and the worlds.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh

from a1_brax.schema import Config, ConfigError, check_minibatches

WORLD_AXIS = "worlds"  # the mesh axis the worlds are split over


def shard_map(fn, mesh: Mesh, in_specs, out_specs):
    """`jax.shard_map` (jax >= 0.7), else the older `jax.experimental.shard_map`.

    Replication checking is off (`check_vma` / `check_rep` False): collectives are explicit, as
    under pmap. With it on, `jax.grad` with respect to the replicated parameters of a per-device
    loss would already sum the gradients over devices (and our `pmean` would then be wrong by a
    factor D); that the replicated outputs really are identical is tested instead
    (tests/test_parallel.py).
    """
    if hasattr(jax, "shard_map"):
        return jax.shard_map(fn, mesh=mesh, in_specs=in_specs, out_specs=out_specs, check_vma=False)
    from jax.experimental.shard_map import shard_map  # jax < 0.7

    return shard_map(fn, mesh, in_specs, out_specs, check_rep=False)


def minibatch_indices(key: jax.Array, num_steps: int, num_worlds: int, num_minibatches: int,
                      world_offset: jax.Array | int = 0) -> jax.Array:
    """(M, B_local) indices into one device's flattened (T * n) batch, index `t * n + w`.

    The ordering, the same for any number of devices D: the worlds form groups of g consecutive
    worlds, g = M / gcd(M, T) (g = 1, one world a group, when M divides T). Each group's T * g
    samples are shuffled by `jax.random.permutation(fold_in(key, global group index))`, and
    minibatch b takes the b-th of M equal slices of every group's shuffled samples. Minibatch b
    of the run is thus the same set of samples whether the worlds sit on one device or are
    split over D (a device holds whole groups and computes only its own groups' permutations, so
    its shard of minibatch b is its groups' b-th slices); a minibatch holds the same number of
    samples of every group (stratified by world). `world_offset` is the global index of this
    device's first world (a multiple of g). Needs g | n, i.e. M | n * T.
    """
    g = num_minibatches // math.gcd(num_minibatches, num_steps)
    size = num_steps * g  # samples of a group
    groups = num_worlds // g
    group_ids = world_offset // g + jnp.arange(groups)
    perms = jax.vmap(lambda j: jax.random.permutation(jax.random.fold_in(key, j), size))(group_ids)
    t, member = perms // g, perms % g  # (groups, size): time step and world within the group
    flat = t * num_worlds + jnp.arange(groups)[:, None] * g + member
    flat = flat.reshape(groups, num_minibatches, size // num_minibatches)
    return flat.transpose(1, 0, 2).reshape(num_minibatches, -1)


def device_count(cfg: Config) -> tuple[int, int]:
    """(devices per process, devices in all) for `train.devices`; ConfigError where the machine
    or the worlds do not allow it."""
    available = jax.local_device_count()
    requested = cfg.train.devices
    if not 0 <= requested <= available:
        raise ConfigError(
            f"config key 'train.devices' = {requested}: must be 0 (all local devices) or 1 to "
            f"{available}, the number of local {jax.local_devices()[0].platform} devices")
    per_process = requested or available
    total = per_process * jax.process_count()
    check_minibatches(cfg, "ppo.num_minibatches", total, f"; 'train.devices' = {requested}")
    return per_process, total


def make_mesh(cfg: Config) -> Mesh | None:
    """The 1-D mesh (axis WORLD_AXIS) of `train.devices` devices of every process, in process
    order (jax.devices() spans all hosts after jax.distributed.initialize()); None for one."""
    per_process, total = device_count(cfg)
    if total == 1:
        return None
    devices = [d for p in range(jax.process_count())
               for d in [d for d in jax.devices() if d.process_index == p][:per_process]]
    return Mesh(np.array(devices), (WORLD_AXIS,))


