"""Domain randomisation and pushes, driven by the curriculum factor k_c.

At each reset a world draws unit variates (stored in `state.info`); the physical values follow
the current k_c at every step (docs/DESIGN.md's reading of the paper):
- torso COM offset  = k_c * U(-r, r) per axis (m),
- friction          = c + k_c * (U(a, b) - c), c = (a + b) / 2,
- motor strength    = c + k_c * (U(a, b) - c) per joint (scales the PD torque and its limit).
Pushes are drawn every control step: a force of `push_force` N in a uniformly random 3-D direction
on the torso with probability `push_force_prob`, a torque of `push_torque` N*m likewise with
`push_torque_prob`; both last `push_duration` seconds and scale with k_c when
`push_follows_curriculum`. A push shorter than the physics step is applied for one substep with
its magnitude scaled by push_duration / sim_dt, which delivers the same impulse (`push_profile`).

Beyond the paper (each off unless configured, configs/profiles/robust.toml, docs/ROBUST.md), with
d ~ U(low, high) drawn at reset and the model's own value as the nominal (1 for a scale):
value = nominal + k_c * (d - nominal), so k_c = 0 is exactly the model. Link masses and inertias
(a scale per body), every body's COM (k_c * U(-r, r) per axis), the leg joints' damping,
frictionloss and armature (one draw a world each), the PD law's kp and kd (a scale per joint), an
action latency (`latency`, substeps) and the contact softness of every geom (solref time constant,
solimp on the segment between two ends).

`physical_values` turns a world's draws into these values; `randomized_model` writes them into an
`mjx.Model` (per step, jitted, vmapped) or a native `mujoco.MjModel` (in place, per episode) alike.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from a1_brax.schema import ConfigError, RandomizationConfig
from a1_brax.robot import Robot

# The draws beyond the paper, each from its own key (so that turning one on leaves the others'
# values as they were): name, shape ("body": one per body), low of the unit variate.
ROBUST_DRAWS = (
    ("rand_mass", ("body",), 0.0),
    ("rand_link_com", ("body", 3), -1.0),
    ("rand_damping", (), 0.0),
    ("rand_frictionloss", (), 0.0),
    ("rand_armature", (), 0.0),
    ("rand_kp", (12,), 0.0),
    ("rand_kd", (12,), 0.0),
    ("rand_latency", (), 0.0),
    ("rand_timeconst", (), 0.0),
    ("rand_solimp", (), 0.0),
)
# Model fields that `physical_values` gives whole (free-joint dofs and columns not drawn: nominal).
MODEL_FIELDS = ("dof_damping", "dof_frictionloss", "dof_armature", "geom_solref", "geom_solimp")


def _robust_on(cfg: RandomizationConfig) -> dict[str, bool]:
    return {
        "rand_mass": bool(cfg.mass_scale_range),
        "rand_link_com": cfg.link_com_range > 0.0,
        "rand_damping": bool(cfg.joint_damping_range),
        "rand_frictionloss": bool(cfg.joint_frictionloss_range),
        "rand_armature": bool(cfg.joint_armature_range),
        "rand_kp": bool(cfg.kp_scale_range),
        "rand_kd": bool(cfg.kd_scale_range),
        "rand_latency": bool(cfg.latency_range),
        "rand_timeconst": bool(cfg.contact_timeconst_range),
        "rand_solimp": bool(cfg.contact_solimp_range),
    }


def sample_draws(rng: jax.Array, cfg: RandomizationConfig, nbody: int) -> dict[str, jax.Array]:
    """Unit variates of one world: com (3,) in U(-1, 1), friction () and motor (12,) in U(0, 1)
    (the paper's), and those of the configured ranges beyond it (`ROBUST_DRAWS`: U(0, 1), the
    link COM in U(-1, 1)); with none configured, exactly the paper's three."""
    k_com, k_fric, k_motor = jax.random.split(rng, 3)
    draws = {
        "rand_com": jax.random.uniform(k_com, (3,), minval=-1.0, maxval=1.0),
        "rand_friction": jax.random.uniform(k_fric, ()),
        "rand_motor": jax.random.uniform(k_motor, (12,)),
    }
    on = _robust_on(cfg)
    keys = jax.random.split(jax.random.fold_in(rng, 1), len(ROBUST_DRAWS))
    for key, (name, shape, low) in zip(keys, ROBUST_DRAWS):
        if on[name]:
            shape = tuple(nbody if n == "body" else n for n in shape)
            draws[name] = jax.random.uniform(key, shape, minval=low, maxval=1.0)
    return draws


def _centred(unit: jax.Array, bounds: tuple[float, float], k_c: jax.Array) -> jax.Array:
    low, high = bounds
    centre = 0.5 * (low + high)
    return centre + k_c * (low + unit * (high - low) - centre)


def _about(unit, bounds, nominal, k_c):
    """nominal + k_c * (d - nominal), d = U(low, high) of the unit variate."""
    low, high = bounds
    return nominal + k_c * (low + unit * (high - low) - nominal)


def latency_substeps(cfg: RandomizationConfig, sim_dt: float) -> tuple[int, int]:
    """(fewest, most) substeps of `latency_range`."""
    low, high = cfg.latency_range
    return int(round(low / sim_dt)), int(round(high / sim_dt))


def physical_values(info: dict, k_c: jax.Array, cfg: RandomizationConfig, robot: Robot) -> dict[str, jax.Array]:
    """The world's physical values at this k_c, from its draws in `info`; the nominal values are
    those of `robot`'s native model and its PD gains.

    Always: com_offset (3,) m (the torso's), friction () and motor_strength (12,). With their
    ranges configured: mass_scale (nbody,), link_com_offset (nbody, 3) m, dof_damping,
    dof_frictionloss, dof_armature (nv,) (the leg joints' drawn, the free joint's nominal),
    kp, kd (12,) (N*m/rad, N*m*s/rad), latency () int32 substeps, geom_solref (ngeom, 2) and
    geom_solimp (ngeom, 5) (every geom's time constant and (dmin, dmax, width) drawn).
    """
    k_c = k_c if cfg.enabled else jnp.zeros_like(k_c)
    out = {
        "com_offset": k_c * cfg.com_range * info["rand_com"],
        "friction": _centred(info["rand_friction"], cfg.friction_range, k_c),
        "motor_strength": _centred(info["rand_motor"], cfg.motor_strength_range, k_c),
    }
    model = robot.mj_model
    if cfg.mass_scale_range:
        out["mass_scale"] = _about(info["rand_mass"], cfg.mass_scale_range, 1.0, k_c)
    if cfg.link_com_range > 0.0:
        out["link_com_offset"] = k_c * cfg.link_com_range * info["rand_link_com"]
    leg = np.isin(np.arange(model.nv), robot.qvel_adr)
    for field, key, bounds in (("dof_damping", "rand_damping", cfg.joint_damping_range),
                               ("dof_frictionloss", "rand_frictionloss", cfg.joint_frictionloss_range),
                               ("dof_armature", "rand_armature", cfg.joint_armature_range)):
        if bounds:
            nominal = jnp.asarray(getattr(model, field), jnp.float32)
            out[field] = jnp.where(leg, _about(info[key], bounds, nominal, k_c), nominal)
    if cfg.kp_scale_range:
        out["kp"] = robot.kp * _about(info["rand_kp"], cfg.kp_scale_range, 1.0, k_c)
    if cfg.kd_scale_range:
        out["kd"] = robot.kd * _about(info["rand_kd"], cfg.kd_scale_range, 1.0, k_c)
    if cfg.latency_range:
        # L in {fewest, ..., most} uniformly at k_c = 1: floor of U(fewest, most + 1), times k_c.
        fewest, most = latency_substeps(cfg, float(model.opt.timestep))
        delay = k_c * (fewest + info["rand_latency"] * (most + 1 - fewest))
        out["latency"] = jnp.minimum(jnp.floor(delay), most).astype(jnp.int32)
    if cfg.contact_timeconst_range:
        nominal = jnp.asarray(model.geom_solref, jnp.float32)
        timeconst = _about(info["rand_timeconst"], cfg.contact_timeconst_range, nominal[:, 0], k_c)
        out["geom_solref"] = nominal.at[:, 0].set(timeconst)
    if cfg.contact_solimp_range:
        nominal = jnp.asarray(model.geom_solimp, jnp.float32)
        hard, soft = (jnp.asarray(end, jnp.float32) for end in cfg.contact_solimp_range)
        drawn = hard + info["rand_solimp"] * (soft - hard)  # (3,) dmin, dmax, width
        out["geom_solimp"] = nominal.at[:, :3].set(nominal[:, :3] + k_c * (drawn - nominal[:, :3]))
    return out


def check_model(robot: Robot, cfg: RandomizationConfig) -> None:
    """ConfigError if a configured range cannot act on this robot's model in MJX."""
    model = robot.mj_model
    if cfg.joint_frictionloss_range and not np.all(model.dof_frictionloss[robot.qvel_adr] > 0.0):
        raise ConfigError(
            "config key 'randomization.joint_frictionloss_range' needs a robot model whose leg joints "
            "have frictionloss > 0 (MJX builds a joint's frictionloss constraint at put_model only "
            f"then); this model's are {model.dof_frictionloss[robot.qvel_adr].tolist()}: set it to []")


def _subtree_matrix(parent: np.ndarray) -> np.ndarray:
    """(nbody, nbody) 1 where body j is in the subtree of body i (i itself included)."""
    n = len(parent)
    out = np.eye(n)
    for j in range(1, n):
        i = j
        while i != 0:
            i = int(parent[i])
            out[i, j] = 1.0
    return out


def randomized_model(model: mjx.Model | mujoco.MjModel, robot: Robot, phys: dict):
    """`model` with the world's physical values `phys` (`physical_values`) written in: the torso
    COM moved, every geom's sliding friction set, and whatever else `phys` holds (masses and
    inertias scaled, COMs moved, joint and contact parameters set). An `mjx.Model` comes back
    as a new model (`replace`, jittable); a `mujoco.MjModel` is changed in place and returned.

    The constants MuJoCo derives once from a model (mj_setConst; MJX's put_model) are not
    recomputed, except body_subtreemass (a sum of masses, updated here). body_invweight0 and
    dof_invweight0 go stale: they only scale the constraints' regulariser (how soft contacts,
    joint limits and frictionloss are, R = (1 - d) / d * invweight), are by definition an
    estimate at qpos0, and move by about as much as the masses and armature do. The native
    copies keep them too, so MJX and native MuJoCo still simulate one model. MJX's set of
    joints with a frictionloss constraint is fixed at put_model (`check_model`).
    """
    xp = np if isinstance(model, mujoco.MjModel) else jnp
    if xp is np:
        ipos = model.body_ipos.copy()
        ipos[robot.trunk_body] += phys["com_offset"]
    else:  # (a scatter: a `where` over every body gives other bits in the compiled step)
        ipos = model.body_ipos.at[robot.trunk_body].add(phys["com_offset"])
    if "link_com_offset" in phys:
        ipos = ipos + phys["link_com_offset"]
    fields = {
        "body_ipos": ipos,
        "geom_friction": xp.where(np.arange(3) == 0, phys["friction"], model.geom_friction),
    }
    if "mass_scale" in phys:
        mass = model.body_mass * phys["mass_scale"]
        fields["body_mass"] = mass
        fields["body_inertia"] = model.body_inertia * phys["mass_scale"][:, None]
        subtree = _subtree_matrix(np.asarray(model.body_parentid))
        fields["body_subtreemass"] = model.body_subtreemass + subtree @ (mass - model.body_mass)
    fields.update({k: phys[k] for k in MODEL_FIELDS if k in phys})
    if xp is np:
        for key, value in fields.items():
            getattr(model, key)[...] = value
        return model
    return model.replace(**fields)


def push_profile(cfg: RandomizationConfig, sim_dt: float) -> tuple[int, float]:
    """(substeps a push lasts, magnitude scale) for a push of `push_duration` seconds."""
    substeps = max(1, int(round(cfg.push_duration / sim_dt)))
    return substeps, min(1.0, cfg.push_duration / sim_dt)


def _unit_vector(rng: jax.Array) -> jax.Array:
    v = jax.random.normal(rng, (3,))
    return v / (jnp.linalg.norm(v) + 1e-9)


def sample_push(rng: jax.Array, k_c: jax.Array, cfg: RandomizationConfig) -> jax.Array:
    """(6,) force (N) and torque (N*m) on the torso for this control step (zeros if none)."""
    if not cfg.enabled:
        return jnp.zeros(6)
    k_fd, k_fp, k_td, k_tp = jax.random.split(rng, 4)
    scale = k_c if cfg.push_follows_curriculum else jnp.ones_like(k_c)
    force = cfg.push_force * _unit_vector(k_fd) * (jax.random.uniform(k_fp) < cfg.push_force_prob)
    torque = cfg.push_torque * _unit_vector(k_td) * (jax.random.uniform(k_tp) < cfg.push_torque_prob)
    return scale * jnp.concatenate([force, torque])
