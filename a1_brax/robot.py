"""The Unitree A1 model: MJCF loading, ids looked up by name, the PD law, and MJX measurements.

Leg order everywhere is FR, FL, RR, RL; joints per leg are hip, thigh, calf (12 in all).
Units: m, kg, s, rad, N, N*m.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx
from mujoco.mjx._src import support as mjx_support

from a1_brax import resources
from a1_brax.config import EnvConfig

ASSET_DIR = resources.asset_dir("a1")
SCENE_XML = ASSET_DIR / "scene.xml"
LEGS = ("FR", "FL", "RR", "RL")
JOINTS = tuple(f"{leg}_{part}_joint" for leg in LEGS for part in ("hip", "thigh", "calf"))
STANDING_POSE = np.array([0.0, 0.9, -1.8] * 4)  # rad, hip/thigh/calf per leg
TORQUE_LIMIT = 33.5  # N*m
CONTACT_FORCE_THRESHOLD = 1.0  # N, normal force above which a foot counts as touching
SETTLE_SECONDS = 1.0  # s of native simulation that bring the standing robot to rest


@dataclasses.dataclass(frozen=True)
class Robot:
    """The compiled A1 and the indices the environment needs, all found by name."""

    mj_model: mujoco.MjModel
    mjx_model: mjx.Model
    trunk_body: int
    trunk_geom: int
    floor_geom: int
    foot_geoms: np.ndarray  # (4,) foot sphere geom ids
    foot_bodies: np.ndarray  # (4,) calf body ids (the foot is part of the calf)
    foot_sites: np.ndarray  # (4,) site ids at the foot centres
    qpos_adr: np.ndarray  # (12,) qpos addresses of the leg joints
    qvel_adr: np.ndarray  # (12,) qvel addresses of the leg joints
    joint_lower: np.ndarray  # (12,) rad
    joint_upper: np.ndarray  # (12,) rad
    standing_pose: np.ndarray  # (12,) rad
    kp: float
    kd: float
    settled_qpos: np.ndarray  # (nq,) the robot at rest on the floor, standing pose, no noise

    @property
    def stand_height(self) -> float:
        """m, the torso height of the settled standing robot."""
        return float(self.settled_qpos[2])

    def pd_torque(self, target, qpos, qvel, strength=1.0):
        """Joint torques (12,) of the PD law, motor strength applied, clipped to the limit."""
        q = qpos[self.qpos_adr]
        qd = qvel[self.qvel_adr]
        tau = self.kp * (target - q) - self.kd * qd
        return strength * jnp.clip(tau, -TORQUE_LIMIT, TORQUE_LIMIT)


def _ids(model: mujoco.MjModel, kind: mujoco.mjtObj, names) -> np.ndarray:
    ids = [mujoco.mj_name2id(model, kind, n) for n in names]
    missing = [n for n, i in zip(names, ids) if i < 0]
    if missing:
        raise ValueError(f"A1 model has no {kind.name} named {missing}")
    return np.array(ids)


def load_mj_model(env_cfg: EnvConfig) -> mujoco.MjModel:
    """The native MuJoCo model with the config's physics options."""
    model = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    model.opt.timestep = env_cfg.sim_dt
    model.opt.iterations = env_cfg.solver_iterations
    model.opt.ls_iterations = env_cfg.ls_iterations
    # The PD law (Robot.pd_torque) clips to strength * TORQUE_LIMIT; MuJoCo must not clip again at
    # the XML's ctrlrange, or a motor strength > 1 would be capped at 33.5 N*m while the torque
    # and work rewards see the unclipped torque.
    model.actuator_ctrllimited[:] = 0
    return model


def _settle(model: mujoco.MjModel, robot_ids: dict, kp: float, kd: float) -> np.ndarray:
    """Drops the robot in its standing pose onto the floor and lets it come to rest."""
    data = mujoco.MjData(model)
    qadr, vadr = robot_ids["qpos_adr"], robot_ids["qvel_adr"]
    data.qpos[qadr] = STANDING_POSE
    mujoco.mj_kinematics(model, data)
    lowest_foot = min(data.site_xpos[s][2] for s in robot_ids["foot_sites"])
    foot_radius = model.geom_size[robot_ids["foot_geoms"][0]][0]
    data.qpos[2] += foot_radius - lowest_foot
    for _ in range(int(SETTLE_SECONDS / model.opt.timestep)):
        tau = kp * (STANDING_POSE - data.qpos[qadr]) - kd * data.qvel[vadr]
        data.ctrl[:] = np.clip(tau, -TORQUE_LIMIT, TORQUE_LIMIT)
        mujoco.mj_step(model, data)
    qpos = data.qpos.copy()
    qpos[:2] = 0.0
    return qpos


@functools.lru_cache(maxsize=8)
def _load_robot_cached(env_cfg: EnvConfig) -> Robot:
    model = load_mj_model(env_cfg)
    joints = _ids(model, mujoco.mjtObj.mjOBJ_JOINT, JOINTS)
    actuators = _ids(model, mujoco.mjtObj.mjOBJ_ACTUATOR, [j.removesuffix("_joint") for j in JOINTS])
    if not np.array_equal(model.actuator_trnid[actuators, 0], joints):
        raise ValueError("A1 actuators do not drive the joints of the same name")
    if not np.array_equal(actuators, np.arange(12)):
        raise ValueError("A1 actuators must be declared in the order of JOINTS")
    ids = dict(
        trunk_body=int(_ids(model, mujoco.mjtObj.mjOBJ_BODY, ["trunk"])[0]),
        trunk_geom=int(_ids(model, mujoco.mjtObj.mjOBJ_GEOM, ["trunk_collision"])[0]),
        floor_geom=int(_ids(model, mujoco.mjtObj.mjOBJ_GEOM, ["floor"])[0]),
        foot_geoms=_ids(model, mujoco.mjtObj.mjOBJ_GEOM, [f"{leg}_foot" for leg in LEGS]),
        foot_bodies=_ids(model, mujoco.mjtObj.mjOBJ_BODY, [f"{leg}_calf" for leg in LEGS]),
        foot_sites=_ids(model, mujoco.mjtObj.mjOBJ_SITE, [f"{leg}_foot" for leg in LEGS]),
        qpos_adr=model.jnt_qposadr[joints].copy(),
        qvel_adr=model.jnt_dofadr[joints].copy(),
    )
    return Robot(
        mj_model=model,
        mjx_model=mjx.put_model(model, impl="jax"),
        joint_lower=model.jnt_range[joints, 0].copy(),
        joint_upper=model.jnt_range[joints, 1].copy(),
        standing_pose=STANDING_POSE.copy(),
        kp=env_cfg.kp,
        kd=env_cfg.kd,
        settled_qpos=_settle(model, ids, env_cfg.kp, env_cfg.kd),
        **ids,
    )


def load_robot(env_cfg: EnvConfig) -> Robot:
    """Loads (once per physics config) the A1 with the config's timestep, solver and gains."""
    return _load_robot_cached(env_cfg)


def quat_to_rotmat(quat: jax.Array) -> jax.Array:
    """(3, 3) rotation matrix (body to world) of a (w, x, y, z) unit quaternion."""
    w, x, y, z = quat
    return jnp.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def roll_pitch(quat: jax.Array) -> jax.Array:
    """(2,) roll and pitch (rad, ZYX Euler angles) of a (w, x, y, z) quaternion."""
    w, x, y, z = quat
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - z * x), -1.0, 1.0))
    return jnp.array([roll, pitch])


def yaw(quat: jax.Array) -> jax.Array:
    """() heading (rad, in (-pi, pi], ZYX Euler angle about the world z) of a (w, x, y, z) quaternion."""
    w, x, y, z = quat
    return jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Measurements:
    """What the observation, reward and termination read off one world's `mjx.Data`."""

    torso_height: jax.Array  # () m, torso (trunk frame origin) above the floor
    torso_xy: jax.Array  # (2,) m, torso position on the floor
    torso_quat: jax.Array  # (4,) w, x, y, z, torso to world
    torso_rotmat: jax.Array  # (3, 3) torso to world
    lin_vel: jax.Array  # (3,) m/s, torso linear velocity in the torso frame
    ang_vel: jax.Array  # (3,) rad/s, torso angular velocity in the torso frame
    world_lin_vel: jax.Array  # (3,) m/s, torso linear velocity in the world frame
    joint_pos: jax.Array  # (12,) rad
    joint_vel: jax.Array  # (12,) rad/s
    foot_force: jax.Array  # (4, 3) N, contact force of the floor on each foot, world frame
    foot_contact: jax.Array  # (4,) 1.0 where a foot's normal force exceeds the threshold
    foot_vel: jax.Array  # (4, 3) m/s, foot-centre linear velocity, world frame
    foot_ang_vel: jax.Array  # (4, 3) rad/s, foot (calf body) angular velocity, world frame
    trunk_contact: jax.Array  # () 1.0 where the trunk box touches the floor


def foot_contact_forces(robot: Robot, data: mjx.Data) -> tuple[jax.Array, jax.Array]:
    """Per foot: (4, 3) world-frame floor-on-foot force (N) and (4,) normal force (N).

    Sums every contact slot whose geom pair is (floor, foot), so no slot index is hard-coded.
    """
    contact = data._impl.contact
    forces = []
    for i in range(contact.dist.shape[0]):
        local = mjx_support.contact_force(robot.mjx_model, data, i)  # (6,) in the contact frame
        forces.append(local[:3])
    local = jnp.stack(forces)  # (ncon, 3): normal, tangent1, tangent2
    world = jnp.einsum("ci,cij->cj", local, contact.frame.reshape(-1, 3, 3))
    # The contact normal points from geom[0] to geom[1]; flip it where the foot is geom[0].
    geom = contact.geom
    pair = (geom[:, 0:1] == robot.floor_geom) & (geom[:, 1:2] == robot.foot_geoms[None])
    pair_rev = (geom[:, 1:2] == robot.floor_geom) & (geom[:, 0:1] == robot.foot_geoms[None])
    sign = pair.astype(jnp.float32) - pair_rev.astype(jnp.float32)  # (ncon, 4)
    foot_world = jnp.einsum("cf,cj->fj", sign, world)
    foot_normal = jnp.einsum("cf,c->f", jnp.abs(sign), local[:, 0])
    return foot_world, foot_normal


def trunk_touches_floor(robot: Robot, data: mjx.Data) -> jax.Array:
    contact = data._impl.contact
    geom = contact.geom
    is_pair = ((geom[:, 0] == robot.floor_geom) & (geom[:, 1] == robot.trunk_geom)) | (
        (geom[:, 1] == robot.floor_geom) & (geom[:, 0] == robot.trunk_geom)
    )
    return jnp.any(is_pair & (contact.dist < 0.0)).astype(jnp.float32)


def body_point_velocity(data: mjx.Data, model: mjx.Model, body: np.ndarray, point: jax.Array):
    """World-frame linear (n, 3) and angular (n, 3) velocity of world points fixed to bodies."""
    cvel = data.cvel[body]  # (n, 6): angular, linear at the subtree COM of the body's root
    origin = data.subtree_com[np.asarray(model.body_rootid)[body]]
    ang = cvel[:, :3]
    lin = cvel[:, 3:] + jnp.cross(ang, point - origin)
    return lin, ang


def measure(robot: Robot, data: mjx.Data) -> Measurements:
    """Reads one world's state. qpos/qvel are the current state; contact quantities and body
    velocities come from the last physics substep's forward pass (one sim_dt behind)."""
    qpos, qvel = data.qpos, data.qvel
    quat = qpos[3:7] / jnp.linalg.norm(qpos[3:7])
    rot = quat_to_rotmat(quat)
    foot_force, foot_normal = foot_contact_forces(robot, data)
    foot_vel, foot_ang_vel = body_point_velocity(
        data, robot.mjx_model, robot.foot_bodies, data.site_xpos[robot.foot_sites]
    )
    return Measurements(
        torso_height=qpos[2],
        torso_xy=qpos[0:2],
        torso_quat=quat,
        torso_rotmat=rot,
        lin_vel=rot.T @ qvel[0:3],
        ang_vel=qvel[3:6],  # a free joint's angular velocity is already in the body frame
        world_lin_vel=qvel[0:3],
        joint_pos=qpos[robot.qpos_adr],
        joint_vel=qvel[robot.qvel_adr],
        foot_force=foot_force,
        foot_contact=(foot_normal > CONTACT_FORCE_THRESHOLD).astype(jnp.float32),
        foot_vel=foot_vel,
        foot_ang_vel=foot_ang_vel,
        trunk_contact=trunk_touches_floor(robot, data),
    )
