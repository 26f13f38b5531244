"""The two robot models against docs/MODEL.md's parameter table, their mirror symmetry, their
collision geometry and the lowest-point formula (all native MuJoCo, no MJX compile)."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from a1_brax import robot as R
from a1_brax.config import load_config

ROBOTS = ("a1", "menagerie_a1")
LEGS = R.LEGS
TABLE = Path(__file__).resolve().parent.parent / "docs" / "MODEL.md"


def _table() -> dict[str, dict[str, str]]:
    """{parameter: {robot: value text}} of docs/MODEL.md's parameter table."""
    text = TABLE.read_text()
    block = text[text.index("<!-- parameters:"):]
    rows = {}
    for line in block.splitlines()[1:]:
        if not line.startswith("|"):
            if rows:
                break
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[0] in ("parameter", "---"):
            continue
        rows[cells[0]] = dict(zip(ROBOTS, cells[1:3]))
    return rows


@pytest.fixture(scope="module", params=ROBOTS)
def model(request):
    return request.param, R.load_mj_model(load_config("forward", {"env.robot": request.param}).env)


def _numbers(text: str) -> np.ndarray:
    return np.array([float(x) for x in text.split()])


def _full_inertia(principal, quat) -> np.ndarray:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(quat, float))
    rot = rot.reshape(3, 3)
    return rot @ np.diag(principal) @ rot.T


def _body_inertia(m, body: str) -> np.ndarray:
    b = m.body(body)
    return _full_inertia(b.inertia, b.iquat)


def _geom(m, name: str):
    return m.geom(name)


def _dof(m, leg: str, part: str) -> int:
    return int(m.joint(f"{leg}_{part}_joint").dofadr[0])


def _value(m, robot: str, key: str):
    """The compiled model's value of a table key (numpy array or str)."""
    kind, _, what = key.partition(".")
    foot = _geom(m, "FR_foot")
    if kind == "mass":
        return np.array([m.body_mass.sum() if what == "total" else
                         m.body(what if what == "trunk" else f"FR_{what}").mass[0]])
    if kind == "com":
        return m.body(what).ipos
    if kind == "inertia":
        t = _body_inertia(m, what)
        return np.array([t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2]])
    if kind == "pos":
        return m.site("FR_foot").pos if what == "foot" else m.body(what).pos
    if kind == "range":
        return m.joint(f"FR_{what}_joint").range
    if kind == "torque_limit":
        limits = m.actuator_forcerange if robot == "menagerie_a1" else m.actuator_ctrlrange
        assert np.all(limits[:, 1] == R.TORQUE_LIMIT) and np.all(limits[:, 0] == -R.TORQUE_LIMIT)
        return np.array([R.TORQUE_LIMIT])
    if kind == "damping":
        return np.array([m.dof_damping[_dof(m, leg, what)] for leg in LEGS])
    if kind in ("frictionloss", "armature"):
        return getattr(m, f"dof_{kind}")[6:]
    if kind == "foot_radius":
        return np.array([foot.size[0]])
    if kind in ("friction", "condim", "solref", "solimp"):
        return np.atleast_1d(getattr(foot, kind))
    if kind == "margin":
        robot_geoms = [g for g in range(m.ngeom) if m.geom_conaffinity[g] and g != m.geom("floor").id]
        return np.unique(m.geom_margin[robot_geoms])
    if kind == "cone":
        return {mujoco.mjtCone.mjCONE_PYRAMIDAL: "pyramidal", mujoco.mjtCone.mjCONE_ELLIPTIC: "elliptic"}[m.opt.cone]
    if kind == "impratio":
        return np.array([m.opt.impratio])
    if kind == "size":
        return _geom(m, what).size[: {"trunk": 3, "FR_hip": 2}.get(what, 3)]
    raise KeyError(key)


def test_table_lists_every_parameter():
    rows = _table()
    assert len(rows) >= 40
    for key in ("mass.trunk", "inertia.trunk", "principal.FR_thigh", "iquat.FR_calf", "damping.thigh",
                "frictionloss", "armature", "torque_limit", "foot_radius", "friction.foot", "solref.foot",
                "solimp.foot", "cone", "impratio", "range.calf", "size.FR_calf"):
        assert key in rows, key


def test_model_matches_the_table(model):
    robot, m = model
    rows = _table()
    for key, values in rows.items():
        want = values[robot]
        if want == "-":
            continue
        if key.startswith(("principal.", "iquat.")):
            continue  # checked together as a tensor below
        got = _value(m, robot, key)
        if isinstance(got, str):
            assert got == want, key
            continue
        expected = _numbers(want)
        got = np.broadcast_to(np.asarray(got, float).ravel(), expected.shape) if np.size(got) == 1 \
            else np.asarray(got, float).ravel()
        if got.size != expected.size:  # one value in the table for every joint
            expected = np.full(got.size, expected[0])
        np.testing.assert_allclose(got, expected, rtol=2e-5, atol=1e-9, err_msg=f"{robot}: {key}")
    for link in ("FR_hip", "FR_thigh", "FR_calf"):
        want = _full_inertia(_numbers(rows[f"principal.{link}"][robot]), _numbers(rows[f"iquat.{link}"][robot]))
        np.testing.assert_allclose(_body_inertia(m, link), want, rtol=1e-4, atol=1e-9, err_msg=f"{robot}: {link}")


def test_inertia_has_cross_terms_and_orientation():
    """The published inertials carry off-diagonal terms (trunk) and rotated principal axes (legs):
    the compiled tensors are not diagonal in the body frame."""
    m = R.load_mj_model(load_config("forward").env)
    for body in ("trunk", "FR_hip", "FR_thigh", "FR_calf"):
        t = _body_inertia(m, body)
        off = np.abs(t - np.diag(np.diag(t))).max()
        assert off > 1e-7, body


def test_both_models_share_kinematics_and_inertials():
    a1 = R.load_mj_model(load_config("forward").env)
    men = R.load_mj_model(load_config("forward", {"env.robot": "menagerie_a1"}).env)
    for body in ["trunk"] + [f"{leg}_{part}" for leg in LEGS for part in ("hip", "thigh", "calf")]:
        for field in ("pos", "ipos", "mass") if body != "trunk" else ("ipos", "mass"):  # (the trunk's pos: where it is dropped)
            np.testing.assert_allclose(getattr(a1.body(body), field), getattr(men.body(body), field),
                                       atol=1e-9, err_msg=f"{body}.{field}")
        np.testing.assert_allclose(_body_inertia(a1, body), _body_inertia(men, body), rtol=1e-5, atol=1e-10)
    for name in R.JOINTS:
        np.testing.assert_allclose(a1.joint(name).range, men.joint(name).range)
        np.testing.assert_allclose(a1.joint(name).axis, men.joint(name).axis)


def test_legs_mirror_front_right(model):
    """Left legs mirror FR in y; rear hips mirror it in x too (their centre of mass and inertia)."""
    _, m = model
    for leg in LEGS:
        sx = -1.0 if leg[0] == "R" else 1.0
        sy = 1.0 if leg[1] == "L" else -1.0
        for part in ("hip", "thigh", "calf"):
            mirror = np.diag([sx if part == "hip" else 1.0, -sy, 1.0])  # FR has sy = -1
            fr, other = m.body(f"FR_{part}"), m.body(f"{leg}_{part}")
            assert other.mass[0] == fr.mass[0]
            np.testing.assert_allclose(other.ipos, mirror @ fr.ipos, atol=1e-9, err_msg=f"{leg}_{part}")
            np.testing.assert_allclose(_body_inertia(m, f"{leg}_{part}"),
                                       mirror @ _body_inertia(m, f"FR_{part}") @ mirror, rtol=1e-4, atol=1e-9)


def test_every_link_collides_with_the_floor_only(model):
    robot, m = model
    floor = m.geom("floor").id
    bodies = {m.body(b).id for b in ["trunk"] + [f"{leg}_{p}" for leg in LEGS for p in ("hip", "thigh", "calf")]}
    colliding = [g for g in range(m.ngeom) if g != floor and (m.geom_contype[g] or m.geom_conaffinity[g])]
    assert bodies == {int(m.geom_bodyid[g]) for g in colliding}  # every link has a colliding geom
    for g in colliding:  # each collides with the floor, and with no other robot geom
        assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 1
    assert m.geom_contype[floor] == 1 and m.geom_conaffinity[floor] == 0


@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 1, 0), (1, 0, 0.0001)])
def test_dropped_robot_rests_on_its_links_not_below_the_floor(model, axis):
    """Dropped from 0.35 m on its side, front or back (rotated 90 or 180 degrees), the robot comes
    to rest on its trunk and legs, the trunk above the floor: the soft contacts give way by less
    than 2.5 cm at the impact and 1.2 cm at rest (Menagerie's A1 lying on the front of its trunk;
    ours by less than 1 mm)."""
    robot, m = model
    r = R.load_robot(load_config("forward", {"env.robot": robot}).env)
    d = mujoco.MjData(m)
    d.qpos[:] = r.settled_qpos
    angle = np.pi if axis[2] else np.pi / 2
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, np.asarray(axis, float) / np.linalg.norm(axis), angle)
    d.qpos[2], d.qpos[3:7] = 0.35, quat
    lowest, low = np.inf, None
    geoms = np.array([g for g in range(m.ngeom) if g != r.floor_geom])
    for _ in range(int(1.5 / m.opt.timestep)):
        d.ctrl[:] = np.clip(r.kp * (r.standing_pose - d.qpos[r.qpos_adr]) - r.kd * d.qvel[r.qvel_adr],
                            -R.TORQUE_LIMIT, R.TORQUE_LIMIT)
        mujoco.mj_step(m, d)
        low = R.geom_lowest_point(d.geom_xpos[geoms], d.geom_xmat.reshape(-1, 3, 3)[geoms], m.geom_type[geoms],
                                  m.geom_size[geoms], xp=np)[:, 2]
        lowest = min(lowest, low.min())
    assert lowest > -0.025
    assert low.min() > (-0.012 if robot == "menagerie_a1" else -0.001)
    assert d.qpos[2] > 0.04  # the trunk centre stays above the floor by about its half-height
    assert np.abs(d.qvel).max() < 0.05  # at rest


def test_lowest_point_matches_mujoco_distance(model):
    """geom_lowest_point against MuJoCo's own signed distance of each geom to the floor and the
    point it finds, over random poses of the whole robot (every primitive type of both models)."""
    robot, m = model
    r = R.load_robot(load_config("forward", {"env.robot": robot}).env)
    rng = np.random.default_rng(0)
    d = mujoco.MjData(m)
    geoms = np.array([g for g in range(m.ngeom) if g != r.floor_geom and m.geom_conaffinity[g]])
    types = {int(m.geom_type[g]) for g in geoms}
    for _ in range(20):
        quat = rng.normal(size=4)
        d.qpos[:] = r.settled_qpos
        d.qpos[2] = rng.uniform(0.0, 0.4)
        d.qpos[3:7] = quat / np.linalg.norm(quat)
        d.qpos[r.qpos_adr] = rng.uniform(r.joint_lower, r.joint_upper)
        mujoco.mj_kinematics(m, d)
        low = R.geom_lowest_point(d.geom_xpos[geoms], d.geom_xmat.reshape(-1, 3, 3)[geoms], m.geom_type[geoms],
                                  m.geom_size[geoms], xp=np)
        fromto = np.zeros(6)
        for g, point in zip(geoms, low):
            dist = mujoco.mj_geomDistance(m, d, r.floor_geom, int(g), 10.0, fromto)
            assert point[2] == pytest.approx(dist, abs=1e-6)
            np.testing.assert_allclose(point, fromto[3:], atol=1e-5)  # MuJoCo's nearest point on the geom
    assert {mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_SPHERE} <= types


def test_floor_clearance_flags_body_and_knee(model):
    """A hip or trunk geom below the floor is a fall contact; a calf alone is a knee contact; the
    penetration is the deepest of them (feet and the foot zone excluded)."""
    robot, m = model
    r = R.load_robot(load_config("forward", {"env.robot": robot}).env)
    d = mujoco.MjData(m)
    d.qpos[:] = r.settled_qpos
    mujoco.mj_kinematics(m, d)
    xpos, xmat = d.geom_xpos.copy(), d.geom_xmat.reshape(-1, 3, 3).copy()
    feet = d.site_xpos[r.foot_sites].copy()
    clear = lambda x: R.floor_clearance(r, x, xmat, feet, xp=np)
    standing = clear(xpos)  # Menagerie's soft feet sink 1 cm, its lower calves bear a little
    assert standing[:2] == (0.0, 0.0) and standing[2] < 5e-4
    knee = next(g for g, fall in zip(r.body_geoms, r.fall_geoms) if not fall)
    sunk = xpos.copy()
    sunk[knee, 2] -= 1.0
    fall, knee_contact, depth = clear(sunk)
    assert (fall, knee_contact) == (0.0, 1.0) and depth > 0.5
    body = next(g for g, fall in zip(r.body_geoms, r.fall_geoms) if fall)
    sunk = xpos.copy()
    sunk[body, 2] = -0.5
    fall, knee_contact, depth = clear(sunk)
    assert (fall, knee_contact) == (1.0, 0.0) and depth > 0.5
    sunk = xpos.copy()
    sunk[r.foot_geoms, 2] -= 1.0  # the feet do not count
    assert clear(sunk) == standing
    # A calf geom touching the floor at its own foot is the foot's contact, not a knee's, and its
    # depth is the foot's sinking, not a penetration (Menagerie's lower calf ends inside the foot
    # sphere); a point of it 5 mm below the floor outside the foot zone counts.
    low = R.geom_lowest_point(xpos[r.body_geoms], xmat[r.body_geoms], m.geom_type[r.body_geoms],
                              m.geom_size[r.body_geoms], xp=np)
    near = np.linalg.norm(low - feet[np.maximum(r.geom_leg, 0)], axis=1) < R.FOOT_ZONE
    assert near.sum() == 4  # one geom a leg ends at the foot
    sunk = xpos.copy()
    sunk[r.body_geoms[near], 2] -= low[near, 2:3][:, 0] + 0.005
    fall, knee_contact, depth = clear(sunk)
    assert (fall, knee_contact, depth) == (0.0, 0.0, 0.0)
    sunk = xpos.copy()
    sunk[r.body_geoms[near], 2] -= low[near, 2:3][:, 0] + 0.005 + 2 * R.FOOT_ZONE
    sunk[r.body_geoms[near], 0] += 2 * R.FOOT_ZONE  # and moved off its foot
    fall, knee_contact, depth = clear(sunk)
    assert (fall, knee_contact) == (0.0, 1.0) and depth == pytest.approx(0.005 + 2 * R.FOOT_ZONE, abs=1e-6)


def test_menagerie_driven_by_the_same_motors_and_names(model):
    """Both robots: 12 torque motors (gain 1, no bias, no clipping by MuJoCo) on the joints in
    JOINTS order, feet and foot sites named alike on the calves."""
    robot, m = model
    assert m.nu == 12
    for i, name in enumerate(R.JOINTS):
        assert m.actuator(i).name == name.removesuffix("_joint")
        assert m.actuator_trnid[i, 0] == m.joint(name).id
    np.testing.assert_array_equal(m.actuator_gainprm[:, 0], 1.0)
    np.testing.assert_array_equal(m.actuator_biasprm[:, :3], 0.0)
    assert not m.actuator_ctrllimited.any()
    for leg in LEGS:
        assert m.geom(f"{leg}_foot").bodyid[0] == m.body(f"{leg}_calf").id
        np.testing.assert_allclose(m.site(f"{leg}_foot").pos, m.geom(f"{leg}_foot").pos)


def test_unknown_robot_is_refused():
    from a1_brax.config import ConfigError

    with pytest.raises(ConfigError, match=re.escape("env.robot")):
        load_config("forward", {"env.robot": "go1"})
