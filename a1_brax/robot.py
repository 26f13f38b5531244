"""The Unitree A1 model: MJCF loading, ids looked up by name, the PD law, and the measurements.

Leg order everywhere is FR, FL, RR, RL; joints per leg are hip, thigh, calf (12 in all).
Units: m, kg, s, rad, N, N*m.

`measure` reads only fields that every MuJoCo implementation fills: native MuJoCo's `MjData`,
MJX-JAX's and MJX-Warp's `mjx.Data` (qpos, qvel, cvel, subtree_com, geom_xpos, geom_xmat,
site_xpos, sensordata). The floor-on-foot contact forces come from one contact sensor per foot
that `load_mj_model` adds to the model.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from a1_brax import backend, resources
from a1_brax.config import ROBOTS, EnvConfig

LEGS = ("FR", "FL", "RR", "RL")
JOINTS = tuple(f"{leg}_{part}_joint" for leg in LEGS for part in ("hip", "thigh", "calf"))
STANDING_POSE = np.array([0.0, 0.9, -1.8] * 4)  # rad, hip/thigh/calf per leg
TORQUE_LIMIT = 33.5  # N*m
CONTACT_FORCE_THRESHOLD = 1.0  # N, normal force above which a foot counts as touching
# Each foot's contact sensor (`foot_contact_sensors`): per contact slot, the number of floor-foot
# contacts found, then the contact force in the contact frame (normal, tangent, tangent) and the
# frame's normal and first tangent in the world frame.
FOOT_SENSOR_DATA = (("found", 1), ("force", 3), ("normal", 3), ("tangent", 3))
_FOOT_SENSOR_SLICES = tuple(zip(np.cumsum([0] + [n for _, n in FOOT_SENSOR_DATA])[:-1].tolist(),
                                [n for _, n in FOOT_SENSOR_DATA]))  # (start, size) of each in a slot
FOOT_CONTACT_SLOTS = 1  # contact points of a foot sphere on the floor plane (MuJoCo's plane-sphere collider)
SETTLE_SECONDS = 1.0  # s of native simulation that bring the standing robot to rest


@dataclasses.dataclass(frozen=True)
class Robot:
    """The compiled A1 and the indices the environment needs, all found by name."""

    name: str  # env.robot
    mj_model: mujoco.MjModel
    mjx_model: mjx.Model
    trunk_body: int
    floor_geom: int
    foot_geoms: np.ndarray  # (4,) foot sphere geom ids
    foot_bodies: np.ndarray  # (4,) calf body ids (the foot is part of the calf)
    foot_sites: np.ndarray  # (4,) site ids at the foot centres
    foot_sensor_adr: np.ndarray  # (4, FOOT_CONTACT_SLOTS * 10) sensordata addresses of the foot contact sensors
    body_geoms: np.ndarray  # (n,) every robot geom but the feet, each of which collides with the floor
    fall_geoms: np.ndarray  # (n,) bool over body_geoms: on the trunk or a hip body (the robot's body)
    geom_leg: np.ndarray  # (n,) int over body_geoms: the leg (index into LEGS) of a geom, -1 on the trunk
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

    def pd_torque(self, target, qpos, qvel, strength=1.0, kp=None, kd=None, xp=jnp):
        """`pd_law` at the leg joints of one world's qpos, qvel; kp, kd (scalars or (12,)) are the
        robot's unless given (a world's randomised gains). `xp`: jax.numpy, or numpy for MjData."""
        return pd_law(target, qpos[self.qpos_adr], qvel[self.qvel_adr], self.kp if kp is None else kp,
                      self.kd if kd is None else kd, strength, xp)


def pd_law(target, q, qd, kp, kd, strength=1.0, xp=jnp):
    """Joint torques (12,) of the PD law towards `target` from joint angles `q` and speeds `qd`,
    clipped to the torque limit, motor strength applied; `xp` is jax.numpy or numpy."""
    return strength * xp.clip(kp * (target - q) - kd * qd, -TORQUE_LIMIT, TORQUE_LIMIT)


def _ids(model: mujoco.MjModel, kind: mujoco.mjtObj, names) -> np.ndarray:
    ids = [mujoco.mj_name2id(model, kind, n) for n in names]
    missing = [n for n, i in zip(names, ids) if i < 0]
    if missing:
        raise ValueError(f"A1 model has no {kind.name} named {missing}")
    return np.array(ids)


def scene_path(robot: str) -> Path:
    """The MJCF scene (robot on a floor) of `env.robot`."""
    if robot not in ROBOTS:
        raise ValueError(f"unknown robot {robot!r}; known robots: {', '.join(ROBOTS)}")
    return resources.asset_dir(robot) / "scene.xml"


def _adapt_menagerie(spec: mujoco.MjSpec) -> None:
    """Menagerie's A1 in the project's conventions: its position servos (kp 100, and the joint
    damping standing in for their velocity gain) become torque motors that the project's PD law
    drives, so both robots take the same joint-position actions; its unnamed foot spheres get the
    names and sites the measurements look up. Its joint damping, frictionloss, armature, soft
    feet, elliptic cone and impratio stay as Menagerie has them (docs/MODEL.md)."""
    for actuator in spec.actuators:
        actuator.set_to_motor()
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
    for leg in LEGS:
        calf = spec.body(f"{leg}_calf")
        feet = [g for g in calf.geoms if g.type == mujoco.mjtGeom.mjGEOM_SPHERE]
        if len(feet) != 1:
            raise ValueError(f"Menagerie A1: expected one foot sphere on {leg}_calf, found {len(feet)}")
        feet[0].name = f"{leg}_foot"
        calf.add_site(name=f"{leg}_foot", pos=feet[0].pos)


def _floor_contacts_only(spec: mujoco.MjSpec) -> None:
    """Every colliding robot geom touches the floor and nothing else (contype 0 / conaffinity 1,
    the floor contype 1 / conaffinity 0): the only contact pairs are robot-vs-floor."""
    for geom in spec.geoms:
        if geom.name == "floor":
            geom.contype, geom.conaffinity = 1, 0
        elif geom.contype or geom.conaffinity:
            geom.contype, geom.conaffinity = 0, 1


def foot_contact_sensors(spec: mujoco.MjSpec) -> None:
    """One contact sensor per foot, `<leg>_foot_contact`: the floor (geom1) against the foot sphere
    (geom2), so that its force is the floor's force on the foot and its normal points from the
    floor into the foot; FOOT_CONTACT_SLOTS slots of FOOT_SENSOR_DATA, deepest contact first.

    Each keeps a one-sample history (`nsample`; its `sensordata` is still the current value):
    MJX-Warp passes bit masks of the sensor types without a history to its kernels as int32,
    which overflow for the contact sensor's type (42) unless jax_enable_x64 is set."""
    fields = mujoco.mjtConDataField
    dataspec = sum(1 << int(getattr(fields, f"mjCONDATA_{name.upper()}")) for name, _ in FOOT_SENSOR_DATA)
    mindist = 1  # the contact sensor's `reduce` attribute: slots sorted by penetration depth
    for leg in LEGS:
        spec.add_sensor(name=f"{leg}_foot_contact", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_GEOM, objname="floor",
                        reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=f"{leg}_foot",
                        intprm=[dataspec, mindist, FOOT_CONTACT_SLOTS], nsample=1)


def load_mj_model(env_cfg: EnvConfig) -> mujoco.MjModel:
    """The native MuJoCo model of `env_cfg.robot` with the config's physics options."""
    spec = mujoco.MjSpec.from_file(str(scene_path(env_cfg.robot)))
    if env_cfg.robot == "menagerie_a1":
        _adapt_menagerie(spec)
    _floor_contacts_only(spec)
    foot_contact_sensors(spec)
    # MJX keeps, per contact dimension, the `max_contact_points` deepest robot-vs-floor contacts
    # for the solver (native MuJoCo ignores it and keeps all): docs/MODEL.md, "Contacts".
    spec.add_numeric(name="max_contact_points", data=[env_cfg.max_contact_points])
    model = spec.compile()
    model.opt.timestep = env_cfg.sim_dt
    model.opt.iterations = env_cfg.solver_iterations
    model.opt.ls_iterations = env_cfg.ls_iterations
    # Euler without implicit joint damping for every robot: cheaper in MJX, and it keeps
    # Menagerie's impratio-100 contacts stable at the env's few solver iterations, where with
    # implicit damping they diverge under pushes (docs/MODEL.md, "Solver").
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    # The PD law (`pd_law`) clips to strength * TORQUE_LIMIT; MuJoCo must not clip again at
    # the XML's ctrlrange, or a motor strength > 1 would be capped at 33.5 N*m while the torque
    # and work rewards see the unclipped torque.
    model.actuator_ctrllimited[:] = 0
    return model


def _settle(model: mujoco.MjModel, robot_ids: dict, kp: float, kd: float) -> np.ndarray:
    """Drops the robot in its standing pose onto the floor and lets it come to rest."""
    data = mujoco.MjData(model)
    qadr, vadr = robot_ids["qpos_adr"], robot_ids["qvel_adr"]
    data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    data.qpos[qadr] = STANDING_POSE
    mujoco.mj_kinematics(model, data)
    lowest_foot = min(data.site_xpos[s][2] for s in robot_ids["foot_sites"])
    foot_radius = model.geom_size[robot_ids["foot_geoms"][0]][0]
    data.qpos[2] += foot_radius - lowest_foot
    for _ in range(int(SETTLE_SECONDS / model.opt.timestep)):
        data.ctrl[:] = pd_law(STANDING_POSE, data.qpos[qadr], data.qvel[vadr], kp, kd, xp=np)
        mujoco.mj_step(model, data)
    qpos = data.qpos.copy()
    qpos[:2] = 0.0
    return qpos


def _geom_ids(model: mujoco.MjModel, floor: int, feet: np.ndarray, trunk: int) -> dict:
    """body_geoms (the robot's colliding geoms but the feet), fall_geoms (which of them are on the
    trunk or a hip body) and geom_leg (the leg each is on, -1 on the trunk)."""
    colliding = (model.geom_contype | model.geom_conaffinity) > 0
    ids = np.array([g for g in range(model.ngeom) if colliding[g] and g != floor and g not in set(feet)])
    leg_of_body = {int(_ids(model, mujoco.mjtObj.mjOBJ_BODY, [f"{leg}_{part}"])[0]): i
                   for i, leg in enumerate(LEGS) for part in ("hip", "thigh", "calf")}
    hips = _ids(model, mujoco.mjtObj.mjOBJ_BODY, [f"{leg}_hip" for leg in LEGS])
    bodies = model.geom_bodyid[ids]
    return dict(body_geoms=ids, fall_geoms=np.isin(bodies, [trunk, *hips]),
                geom_leg=np.array([leg_of_body.get(int(b), -1) for b in bodies]))


@functools.lru_cache(maxsize=8)
def load_robot(env_cfg: EnvConfig) -> Robot:
    """Loads (once per physics config) the robot `env_cfg.robot` with the config's timestep,
    solver and gains."""
    model = load_mj_model(env_cfg)
    joints = _ids(model, mujoco.mjtObj.mjOBJ_JOINT, JOINTS)
    actuators = _ids(model, mujoco.mjtObj.mjOBJ_ACTUATOR, [j.removesuffix("_joint") for j in JOINTS])
    if not np.array_equal(model.actuator_trnid[actuators, 0], joints):
        raise ValueError("A1 actuators do not drive the joints of the same name")
    if not np.array_equal(actuators, np.arange(12)):
        raise ValueError("A1 actuators must be declared in the order of JOINTS")
    trunk = int(_ids(model, mujoco.mjtObj.mjOBJ_BODY, ["trunk"])[0])
    floor = int(_ids(model, mujoco.mjtObj.mjOBJ_GEOM, ["floor"])[0])
    feet = _ids(model, mujoco.mjtObj.mjOBJ_GEOM, [f"{leg}_foot" for leg in LEGS])
    if np.any(model.geom_type[feet] != mujoco.mjtGeom.mjGEOM_SPHERE) or model.geom_type[floor] != mujoco.mjtGeom.mjGEOM_PLANE:
        raise ValueError("the foot contact sensors expect sphere feet on a plane floor (FOOT_CONTACT_SLOTS)")
    sensors = _ids(model, mujoco.mjtObj.mjOBJ_SENSOR, [f"{leg}_foot_contact" for leg in LEGS])
    ids = dict(
        trunk_body=trunk, floor_geom=floor, foot_geoms=feet,
        foot_bodies=_ids(model, mujoco.mjtObj.mjOBJ_BODY, [f"{leg}_calf" for leg in LEGS]),
        foot_sites=_ids(model, mujoco.mjtObj.mjOBJ_SITE, [f"{leg}_foot" for leg in LEGS]),
        foot_sensor_adr=model.sensor_adr[sensors][:, None] + np.arange(model.sensor_dim[sensors[0]]),
        **_geom_ids(model, floor, feet, trunk),
        qpos_adr=model.jnt_qposadr[joints].copy(),
        qvel_adr=model.jnt_dofadr[joints].copy(),
    )
    return Robot(
        name=env_cfg.robot,
        mj_model=model,
        mjx_model=backend.put_model(model, env_cfg.impl),
        joint_lower=model.jnt_range[joints, 0].copy(),
        joint_upper=model.jnt_range[joints, 1].copy(),
        standing_pose=STANDING_POSE.copy(),
        kp=env_cfg.kp,
        kd=env_cfg.kd,
        settled_qpos=_settle(model, ids, env_cfg.kp, env_cfg.kd),
        **ids,
    )


def quat_to_rotmat(quat: jax.Array, xp=jnp) -> jax.Array:
    """(3, 3) rotation matrix (body to world) of a (w, x, y, z) unit quaternion; `xp` is
    jax.numpy or numpy."""
    w, x, y, z = quat
    return xp.array([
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
    fall_contact: jax.Array  # () 1.0 where a trunk or hip geom reaches the floor
    knee_contact: jax.Array  # () 1.0 where a thigh or calf geom (not a foot) reaches the floor
    penetration: jax.Array  # () m, the deepest point of any non-foot geom below the floor (>= 0)


def foot_contact_forces(robot: Robot, data, xp=jnp) -> tuple[jax.Array, jax.Array]:
    """Per foot: (4, 3) world-frame floor-on-foot force (N) and (4,) normal force (N), from the
    foot contact sensors in `data.sensordata` (`mjx.Data` of either implementation, or native
    `MjData` with `xp` = numpy), summed over the sensors' slots; a slot without a contact is 0."""
    sensed = xp.asarray(data.sensordata)[robot.foot_sensor_adr].reshape(4, FOOT_CONTACT_SLOTS, -1)
    found, force, normal, tangent = (sensed[..., a:a + n] for a, n in _FOOT_SENSOR_SLICES)
    active = (xp.arange(FOOT_CONTACT_SLOTS)[:, None] < found).astype(sensed.dtype)  # (4, slots, 1)
    force = active * force
    frame = xp.stack([normal, tangent, xp.cross(normal, tangent)], axis=-2)  # (4, slots, 3, 3): rows
    world = xp.einsum("fsi,fsij->fj", force, frame)
    return world, xp.sum(force[..., 0], axis=-1)


FOOT_ZONE = 0.03  # m: a thigh or calf geom touching the floor this close to its foot's centre is the foot's contact


def geom_lowest_point(xpos, xmat, geom_type: np.ndarray, geom_size: np.ndarray, xp=jnp):
    """(n, 3) m, the lowest point of each primitive geom (sphere, capsule, cylinder, box,
    ellipsoid), exactly, from its world position (n, 3) and orientation (n, 3, 3); `geom_type` and
    `geom_size` are the model's (static). Where several points are lowest (a face or an edge
    level) it is one of them. The floor is the plane z = 0, so a negative z is that geom's
    penetration. `xp` is jax.numpy (MJX) or numpy (native MuJoCo)."""
    down = xp.asarray([0.0, 0.0, -1.0])
    size = xp.asarray(geom_size)
    radius, half = size[:, :1], size[:, 1:2]
    axis = xmat[..., :, 2]  # (n, 3): each geom's z axis in the world
    toward_floor = -xp.sign(axis[..., 2:3])  # which end of a capsule or cylinder is lower
    end = xpos + toward_floor * half * axis
    across = down + axis[..., 2:3] * axis  # the part of "down" across a cylinder's axis
    across_norm = xp.sqrt(xp.sum(across**2, axis=-1, keepdims=True))
    rim = xp.where(across_norm > 1e-9, across / xp.maximum(across_norm, 1e-9), 0.0)
    corner = xp.einsum("nij,nj->ni", xmat, -xp.sign(xmat[..., 2, :]) * size)
    shape = xp.einsum("nij,nj,nkj->nik", xmat, size**2, xmat)  # ellipsoid: R S^2 R^T
    reach = shape[..., :, 2] / xp.sqrt(xp.maximum(shape[..., 2, 2:3], 1e-12))
    lowest = {
        mujoco.mjtGeom.mjGEOM_SPHERE: xpos + radius * down,
        mujoco.mjtGeom.mjGEOM_CAPSULE: end + radius * down,
        mujoco.mjtGeom.mjGEOM_CYLINDER: end + radius * rim,
        mujoco.mjtGeom.mjGEOM_BOX: xpos + corner,
        mujoco.mjtGeom.mjGEOM_ELLIPSOID: xpos - reach,
    }
    unknown = set(int(t) for t in np.unique(geom_type)) - set(int(k) for k in lowest)
    if unknown:
        raise ValueError(f"geom types {sorted(unknown)} have no lowest-point formula")
    out = xp.zeros_like(xpos)
    for kind, point in lowest.items():
        out = xp.where(xp.asarray(geom_type == kind)[:, None], point, out)
    return out


def floor_clearance(robot: Robot, geom_xpos, geom_xmat, foot_pos, xp=jnp):
    """(fall_contact, knee_contact, penetration) of `Measurements` from the geoms' poses and the
    feet's centres (4, 3): a trunk or hip geom on the floor is a fall contact; a thigh or calf geom
    on the floor is a knee contact unless it touches within FOOT_ZONE of its own foot's centre
    (Menagerie's lower calf ends inside its foot sphere and bears on the floor with it); the
    penetration (m, >= 0) is the deepest point below the floor of any of them outside that zone
    (a point inside it sinks only as deep as the foot's contact lets the foot sink)."""
    g = robot.body_geoms
    model = robot.mj_model
    low = geom_lowest_point(geom_xpos[g], geom_xmat[g], model.geom_type[g], model.geom_size[g], xp)
    touching = low[:, 2] <= 0.0
    fall_geom = xp.asarray(robot.fall_geoms)
    at_foot = xp.sqrt(xp.sum((low - foot_pos[xp.asarray(np.maximum(robot.geom_leg, 0))]) ** 2, axis=-1)) < FOOT_ZONE
    fall = xp.any(touching & fall_geom)
    body = fall_geom | ~at_foot
    knee = xp.any(touching & body & ~fall_geom)
    depth = xp.max(xp.where(body, -low[:, 2], 0.0))
    return fall.astype(xp.float32), knee.astype(xp.float32), xp.maximum(depth, 0.0)


def body_point_velocity(data, model, body: np.ndarray, point: jax.Array, xp=jnp):
    """World-frame linear (n, 3) and angular (n, 3) velocity of world points fixed to bodies
    (`data`, `model`: MJX's, or native MuJoCo's with `xp` = numpy)."""
    cvel = data.cvel[body]  # (n, 6): angular, linear at the subtree COM of the body's root
    origin = data.subtree_com[np.asarray(model.body_rootid)[body]]
    ang = cvel[:, :3]
    lin = cvel[:, 3:] + xp.cross(ang, point - origin)
    return lin, ang


def measure(robot: Robot, data, xp=jnp) -> Measurements:
    """Reads one world's state off `mjx.Data` (either implementation), or off native MuJoCo's
    `MjData` with `xp` = numpy. qpos/qvel are the current state; contact quantities and body
    velocities come from the last physics substep's forward pass (one sim_dt behind)."""
    qpos, qvel = xp.asarray(data.qpos), xp.asarray(data.qvel)
    quat = qpos[3:7] / xp.linalg.norm(qpos[3:7])
    rot = quat_to_rotmat(quat, xp)
    foot_force, foot_normal = foot_contact_forces(robot, data, xp)
    foot_vel, foot_ang_vel = body_point_velocity(
        data, robot.mj_model, robot.foot_bodies, data.site_xpos[robot.foot_sites], xp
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
        foot_contact=(foot_normal > CONTACT_FORCE_THRESHOLD).astype(xp.float32),
        foot_vel=foot_vel,
        foot_ang_vel=foot_ang_vel,
        **dict(zip(("fall_contact", "knee_contact", "penetration"),
                   floor_clearance(robot, data.geom_xpos, data.geom_xmat.reshape(-1, 3, 3),
                                   data.site_xpos[robot.foot_sites], xp))),
    )
