"""The MJX implementation behind the environment, chosen by `env.impl` (docs/WARP.md).

- "auto": "warp" where JAX runs on a GPU and warp-lang imports, else "jax" (`resolve_impl`):
          the faster of the two on each, as measured (docs/WARP.md).
- "jax":  MJX-JAX, the physics written in JAX (runs on any JAX device).
- "warp": MJX-Warp, MuJoCo Warp's kernels called from JAX (a CUDA GPU, or Warp's CPU device);
          needs the `warp-lang` package (`pip install -e ".[warp]"`).

Both take the same `mujoco.MjModel` and give an `mjx.Model` and one world's `mjx.Data` that
`mjx.step` / `mjx.forward` accept under `jax.jit`, `jax.vmap` (over worlds) and `lax.scan`. Under
vmap, MJX-Warp runs all the worlds of one `mjx.step` as one batched Warp call. Its contacts live in
one pool shared by the worlds of that call (`naconmax` slots in all), its constraint rows in a
per-world array (`njmax` rows a world); rows or contacts beyond them are dropped. `make_data`
sizes both from upper bounds on what one world of the model can produce.
"""

from __future__ import annotations

import jax
import mujoco
import numpy as np
from mujoco import mjx

from a1_brax.schema import ALLOWED, ConfigError

IMPLS = tuple(i for i in ALLOWED["env.impl"] if i != "auto")  # the implementations: "jax", "warp"

_G = mujoco.mjtGeom
# Most contact points MuJoCo's colliders report for one geom pair, by (lower type, higher type);
# the pairs not listed (meshes, ellipsoids and cylinders against each other, height fields, SDFs)
# are bounded by mujoco.mjMAXCONPAIR.
_PAIR_CONTACT_TABLE = """
    PLANE SPHERE 1    PLANE CAPSULE 2    PLANE ELLIPSOID 1   PLANE CYLINDER 4   PLANE BOX 4
    SPHERE SPHERE 1   SPHERE CAPSULE 1   SPHERE CYLINDER 1   SPHERE BOX 1
    CAPSULE CAPSULE 2 CAPSULE BOX 2      BOX BOX 8
"""
_words = _PAIR_CONTACT_TABLE.split()
PAIR_CONTACTS = {(getattr(_G, f"mjGEOM_{a}"), getattr(_G, f"mjGEOM_{b}")): int(n)
                 for a, b, n in zip(_words[0::3], _words[1::3], _words[2::3])}
# Constraint rows of one equality constraint, by type.
EQUALITY_ROWS = {mujoco.mjtEq.mjEQ_CONNECT: 3, mujoco.mjtEq.mjEQ_WELD: 6,
                 mujoco.mjtEq.mjEQ_JOINT: 1, mujoco.mjtEq.mjEQ_TENDON: 1}


def warp_installed() -> bool:
    """Whether the `warp-lang` package (module `warp`) imports, as MJX-Warp needs."""
    try:
        import warp  # noqa: F401
    except (ImportError, RuntimeError):
        return False
    return True


def resolve_impl(impl: str) -> str:
    """The implementation (one of `IMPLS`) that `env.impl` = `impl` runs: itself, or for "auto"
    "warp" where JAX's default backend is a GPU and warp-lang imports, else "jax"."""
    if impl != "auto":
        return impl
    return "warp" if jax.default_backend() == "gpu" and warp_installed() else "jax"


def impl_name(impl: str) -> str:
    """What the start lines call the implementation `env.impl` = `impl` runs: "MJX-JAX" or "MJX-Warp"."""
    return {"jax": "MJX-JAX", "warp": "MJX-Warp"}[resolve_impl(impl)]


def _check_installed(impl: str) -> None:
    if impl == "warp" and not warp_installed():
        raise ConfigError("config key 'env.impl' = 'warp' needs the warp-lang package: "
                          "pip install -e \".[warp]\" (or set env.impl = \"jax\")")


def collision_pairs(mj_model: mujoco.MjModel) -> list[tuple[int, int, int]]:
    """(geom1, geom2, condim) of every geom pair that MuJoCo's collision filter lets collide:
    the explicit `<pair>`s, then the geom pairs whose contype/conaffinity match, that are not in
    one body or in bodies welded together, not parent and child (unless the filterparent flag is
    disabled) and not `<exclude>`d. A pair listed both ways is counted twice (an upper bound)."""
    m = mj_model
    pairs = [(int(g1), int(g2), int(dim)) for g1, g2, dim in zip(m.pair_geom1, m.pair_geom2, m.pair_dim)]
    weld = m.body_weldid
    weld_parent = weld[m.body_parentid[weld]]
    filter_parent = not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT
    excluded = set(int(s) for s in m.exclude_signature)
    for g1 in range(m.ngeom):
        for g2 in range(g1 + 1, m.ngeom):
            if not (m.geom_contype[g1] & m.geom_conaffinity[g2] or m.geom_contype[g2] & m.geom_conaffinity[g1]):
                continue
            b1, b2 = sorted((int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])))
            w1, w2 = weld[b1], weld[b2]
            if w1 == w2:
                continue
            if filter_parent and w1 != 0 and w2 != 0 and (w1 == weld_parent[b2] or w2 == weld_parent[b1]):
                continue
            if (b1 << 16) + b2 in excluded:
                continue
            pairs.append((g1, g2, int(max(m.geom_condim[g1], m.geom_condim[g2]))))
    return pairs


def _pair_contacts(mj_model: mujoco.MjModel, g1: int, g2: int) -> int:
    t1, t2 = sorted((int(mj_model.geom_type[g1]), int(mj_model.geom_type[g2])))
    return PAIR_CONTACTS.get((_G(t1), _G(t2)), mujoco.mjMAXCONPAIR)


def contact_capacity(mj_model: mujoco.MjModel) -> int:
    """Upper bound on the contacts of one world: contact points summed over `collision_pairs`."""
    return sum(_pair_contacts(mj_model, g1, g2) for g1, g2, _ in collision_pairs(mj_model))


def constraint_capacity(mj_model: mujoco.MjModel) -> int:
    """Upper bound on the constraint rows of one world: every contact point of `collision_pairs`
    (condim 1: one row; else 2 (condim - 1) in a pyramidal cone, condim in an elliptic one), one
    row per limited joint or tendon and per DOF or tendon with friction loss, and the rows of the
    equality constraints."""
    m = mj_model
    elliptic = m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    rows = 0
    for g1, g2, dim in collision_pairs(m):
        per_contact = 1 if dim == 1 else (dim if elliptic else 2 * (dim - 1))
        rows += _pair_contacts(m, g1, g2) * per_contact
    rows += int(np.sum(m.jnt_limited)) + int(np.sum(m.tendon_limited))
    rows += int(np.sum(m.dof_frictionloss > 0)) + int(np.sum(m.tendon_frictionloss > 0))
    for eq_type in m.eq_type:
        if int(eq_type) not in EQUALITY_ROWS:
            raise ValueError(f"no row count for equality constraints of type {mujoco.mjtEq(eq_type).name}")
        rows += EQUALITY_ROWS[int(eq_type)]
    return rows


def put_model(mj_model: mujoco.MjModel, impl: str) -> mjx.Model:
    """The `mjx.Model` of `mj_model` for the implementation `impl` (one of `IMPLS`, or "auto":
    `resolve_impl`).

    For "warp", without MuJoCo Warp's notes that the solver or its line search used all their
    iterations: the env runs a fixed few (`env.solver_iterations`, `env.ls_iterations`) on
    purpose, and MuJoCo Warp would print the note from its kernels for every world on every
    substep. Its notes on overflowing buffers (contacts past `naconmax`, rows past `njmax`) stay.
    MJX has no public setting for this: it is the Warp option `warn_overflow` (`_quiet_solver`).
    """
    impl = resolve_impl(impl)
    _check_installed(impl)
    model = mjx.put_model(mj_model, impl=impl)
    return _quiet_solver(model) if impl == "warp" else model


def _quiet_solver(model: mjx.Model) -> mjx.Model:
    """`model` (MJX-Warp) with the solver's and line search's iteration-limit notes turned off:
    the one place the package sets an MJX implementation field (`Option._impl`), as MuJoCo
    Warp's documentation does (`m.opt.warn_overflow &= ~OverflowType.ITERATIONS`)."""
    from mujoco.mjx.third_party.mujoco_warp import OverflowType

    option = model.opt._impl
    quiet = int(option.warn_overflow) & ~int(OverflowType.ITERATIONS | OverflowType.LS_ITERATIONS)
    return model.replace(opt=model.opt.replace(_impl=option.replace(warn_overflow=quiet)))


def make_data(mj_model: mujoco.MjModel, impl: str, num_worlds: int) -> mjx.Data:
    """One world's `mjx.Data` (at qpos0) for `impl`, to be vmapped over at most `num_worlds`
    worlds per `mjx.step`: for "warp" with a contact pool of `num_worlds * contact_capacity`
    and `constraint_capacity` constraint rows a world (MJX-JAX sizes its arrays itself). `impl`:
    one of `IMPLS`, or "auto" (`resolve_impl`)."""
    impl = resolve_impl(impl)
    _check_installed(impl)
    if impl == "jax":
        return mjx.make_data(mj_model, impl="jax")
    return mjx.make_data(mj_model, impl="warp", naconmax=num_worlds * contact_capacity(mj_model),
                         njmax=constraint_capacity(mj_model))
