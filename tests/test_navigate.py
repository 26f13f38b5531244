"""a1_brax/navigate.py: the pursuit law on hand-computed cases, waypoint switching, and the CLI end
to end with a tiny untrained omni policy (files, JSON schema, numbers in range)."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a1_brax import checkpoint, navigate, networks as nets
from a1_brax.config import ConfigError, load_config
from a1_brax.env import make_env
from a1_brax.robot import yaw

GAINS = navigate.PursuitGains()  # v_max 0.8 m/s, w_max 1 rad/s, k_yaw 2, slow 0.5 m, reach 0.3 m


def command(pose, waypoint, gains=GAINS):
    pose, waypoint = jnp.asarray(pose, jnp.float32), jnp.asarray(waypoint, jnp.float32)
    return np.asarray(navigate.pursuit_command(pose, waypoint, gains))


def test_default_gains():
    g = GAINS
    assert (g.v_max, g.w_max, g.k_yaw, g.slow_radius, g.reach_radius) == (0.8, 1.0, 2.0, 0.5, 0.3)
    with pytest.raises(ConfigError, match="reach_radius"):
        navigate.PursuitGains(reach_radius=0.0)


def test_waypoint_straight_ahead_walks_at_full_speed():
    np.testing.assert_allclose(command([0.0, 0.0, 0.0], [2.0, 0.0]), [0.8, 0.0, 0.0], atol=1e-6)
    # The same seen from elsewhere, heading 90 degrees: straight ahead is +y.
    np.testing.assert_allclose(command([1.0, 1.0, math.pi / 2], [1.0, 4.0]), [0.8, 0.0, 0.0], atol=1e-6)


def test_waypoint_behind_left_turns_on_the_spot():
    # e = atan2(0.5, -1) = 2.678 rad: cos e < 0, so no forward speed; W_z = clip(2 e, +-1) = +1.
    np.testing.assert_allclose(command([0.0, 0.0, 0.0], [-1.0, 0.5]), [0.0, 0.0, 1.0], atol=1e-6)
    # Abeam on the right: e = -pi/2, cos e = 0, turn right at the limit.
    np.testing.assert_allclose(command([0.0, 0.0, 0.0], [0.0, -1.0]), [0.0, 0.0, -1.0], atol=1e-6)


def test_heading_error_wraps_around():
    # Facing yaw 3.0 rad, waypoint in direction -3.0 rad: the raw difference -6.0 wraps to 2 pi - 6 = 0.2832
    # rad, a small left turn (W_z = 2 * 0.2832), not a turn the long way round.
    e = 2 * math.pi - 6.0
    waypoint = [2 * math.cos(-3.0), 2 * math.sin(-3.0)]
    np.testing.assert_allclose(command([0.0, 0.0, 3.0], waypoint), [0.8 * math.cos(e), 0.0, 2 * e], atol=1e-5)
    wrapped = np.asarray(navigate.wrap_angle(jnp.array([1.5 * math.pi, -1.5 * math.pi, math.pi, 0.3])))
    np.testing.assert_allclose(wrapped, [-0.5 * math.pi, 0.5 * math.pi, -math.pi, 0.3], atol=1e-6)


def test_slows_down_near_the_waypoint():
    # d = 0.25 m < slow_radius 0.5 m: half speed; small heading error e = atan2(0.05, 0.25) = 0.1974 rad.
    e = math.atan2(0.05, 0.25)
    d = math.hypot(0.25, 0.05)
    np.testing.assert_allclose(command([0.0, 0.0, 0.0], [0.25, 0.05]),
                               [0.8 * math.cos(e) * d / 0.5, 0.0, 2 * e], atol=1e-6)


def test_reaching_switches_to_the_next_waypoint_then_stops():
    waypoints = jnp.array([[1.0, 0.0], [1.0, 1.0]])
    index, reached_at = jnp.asarray(0), jnp.array([-1, -1])
    index, reached_at = navigate.advance(index, reached_at, jnp.array([0.5, 0.0]), waypoints, 7, GAINS)
    assert int(index) == 0 and reached_at.tolist() == [-1, -1]  # 0.5 m away: not yet
    index, reached_at = navigate.advance(index, reached_at, jnp.array([0.8, 0.1]), waypoints, 8, GAINS)
    assert int(index) == 1 and reached_at.tolist() == [8, -1]  # 0.22 m < 0.3 m: reached at step 8
    index, reached_at = navigate.advance(index, reached_at, jnp.array([0.8, 0.1]), waypoints, 9, GAINS)
    assert int(index) == 1 and reached_at.tolist() == [8, -1]  # the target is now (1, 1)
    pose = jnp.array([1.0, 0.2, 0.0])
    np.testing.assert_allclose(np.asarray(navigate.waypoint_command(pose, waypoints, index, GAINS)),
                               [0.0, 0.0, 1.0], atol=1e-6)  # (1, 1) is abeam left: turn
    index, reached_at = navigate.advance(index, reached_at, jnp.array([1.1, 0.9]), waypoints, 30, GAINS)
    assert int(index) == 2 and reached_at.tolist() == [8, 30]
    np.testing.assert_array_equal(np.asarray(navigate.waypoint_command(pose, waypoints, index, GAINS)), 0.0)
    index, reached_at = navigate.advance(index, reached_at, jnp.array([1.0, 1.0]), waypoints, 31, GAINS)
    assert int(index) == 2 and reached_at.tolist() == [8, 30]  # nothing after the last


def test_torso_pose_reads_the_yaw():
    half = 0.35
    quat = jnp.array([math.cos(half), 0.0, 0.0, math.sin(half)])  # yaw 0.7 rad about z
    qpos = jnp.concatenate([jnp.array([0.3, -0.2, 0.25]), 2.0 * quat, jnp.zeros(12)])  # not normalised
    np.testing.assert_allclose(np.asarray(navigate.torso_pose(qpos)), [0.3, -0.2, 0.7], atol=1e-6)
    assert float(yaw(jnp.array([0.0, 0.0, 0.0, 1.0]))) == pytest.approx(math.pi)


def test_parse_waypoints():
    np.testing.assert_array_equal(navigate.parse_waypoints("2,0 2,2  -1.5,0.5"), [[2, 0], [2, 2], [-1.5, 0.5]])
    for bad in ("2,0 2", "a,b", "1,2,3", ""):
        with pytest.raises(ValueError):
            navigate.parse_waypoints(bad)


@pytest.fixture(scope="module")
def tiny_policies(tmp_path_factory):
    """An untrained [16, 16] omni policy and a forward one, with the envs' normalisers."""
    out = {}
    for task in ("omni", "forward"):
        cfg = load_config(task, {"ppo.hidden_sizes": [16, 16]})
        env = make_env(cfg)
        networks = nets.make_networks(12, cfg.ppo)
        params = nets.init_params(jax.random.PRNGKey(0), networks, env.observation_size, cfg.ppo)
        path = tmp_path_factory.mktemp(task) / "policy.msgpack"
        checkpoint.save_policy(path, cfg, params, nets.Normalizer(*env.obs_normalizer()), update=2)
        out[task] = path
    return out


def test_cli_end_to_end(tiny_policies, tmp_path, capsys):
    video = tmp_path / "nav.gif"
    max_steps = 30
    rc = navigate.main(["--checkpoint", str(tiny_policies["omni"]), "--waypoints", "0.1,0 1,0 1,1",
                        "--trials", "3", "--max-steps", str(max_steps), "--out", str(tmp_path),
                        "--video", str(video)])
    assert rc == 0
    result = json.loads((tmp_path / "navigate.json").read_text())
    assert {"checkpoint", "update", "engine", "max_steps", "ctrl_dt", "gains", "trials", "reach_rate", "falls",
            "waypoints", "figure", "video"} <= set(result)
    assert result["trials"] == 3 and result["engine"] == "mjx" and 0 <= result["falls"] <= 3
    assert 0.0 <= result["reach_rate"] <= 1.0
    fractions = [w["reach_fraction"] for w in result["waypoints"]]
    assert [w["waypoint"] for w in result["waypoints"]] == [[0.1, 0.0], [1.0, 0.0], [1.0, 1.0]]
    assert all(0.0 <= f <= 1.0 for f in fractions) and fractions == sorted(fractions, reverse=True)
    assert result["reach_rate"] == fractions[-1]  # waypoints are reached in order
    # The first waypoint lies within reach of the start: reached after the first step (10 ms).
    assert fractions[0] == 1.0 and result["waypoints"][0]["time_s"]["mean"] == pytest.approx(0.01)
    for w in result["waypoints"]:
        assert w["time_s"] is None or 0.0 < w["time_s"]["mean"] <= max_steps * result["ctrl_dt"]
    assert "reach rate" in (tmp_path / "navigate.md").read_text() and "reach rate" in capsys.readouterr().out
    assert (tmp_path / "navigate_paths.png").stat().st_size > 5000
    assert video.stat().st_size > 1000


def test_cli_refuses_a_specialist_and_bad_waypoints(tiny_policies, capsys):
    assert navigate.main(["--checkpoint", str(tiny_policies["forward"]), "--waypoints", "1,0"]) == 2
    err = capsys.readouterr().err
    assert "task 'forward' (49 observations)" in err and "needs an omni policy" in err
    assert navigate.main(["--checkpoint", str(tiny_policies["omni"]), "--waypoints", "1,0 x"]) == 2
    assert "not 'x,y'" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="one of them"):  # the library call: one policy source
        navigate.run_navigation(np.array([[1.0, 0.0]]), tiny_policies["omni"], tiny_policies["omni"])
    with pytest.raises(ConfigError, match="must be >= 1"):
        navigate.run_navigation(np.array([[1.0, 0.0]]), tiny_policies["omni"], trials=0)
    with pytest.raises(SystemExit):  # MJX is the one engine: no --engine to choose it
        navigate.main(["--checkpoint", str(tiny_policies["omni"]), "--waypoints", "1,0", "--engine", "mjx"])
    assert "unrecognized arguments: --engine" in capsys.readouterr().err


def test_skill_index_picks_forward_ahead_and_the_turn_towards_the_waypoint():
    ahead = command([0.0, 0.0, 0.0], [2.0, 0.0])  # V_x^ = v_max
    left_behind = command([0.0, 0.0, 0.0], [-1.0, 1.0])  # V_x^ = 0, W_z^ > 0
    right_abeam = command([0.0, 0.0, 0.0], [0.0, -2.0])  # V_x^ = 0, W_z^ < 0
    off_50_degrees = command([0.0, 0.0, 0.0], [2 * math.cos(0.87), 2 * math.sin(0.87)])  # cos > 1/2
    off_70_degrees = command([0.0, 0.0, 0.0], [2 * math.cos(1.22), 2 * math.sin(1.22)])  # cos < 1/2
    picks = [int(navigate.skill_index(jnp.asarray(c), GAINS))
             for c in (ahead, left_behind, right_abeam, off_50_degrees, off_70_degrees)]
    assert picks == [0, 1, 2, 0, 1]  # forward, turn_ccw, turn_cw, forward, turn_ccw
    assert navigate.SKILLS == ("forward", "turn_ccw", "turn_cw")


def test_cli_with_the_shipped_skills(tmp_path):
    """The shipped specialists, composed: a short trial towards a waypoint straight ahead."""
    policies = navigate.Path(__file__).resolve().parents[1] / "policies"
    rc = navigate.main(["--skills", str(policies), "--waypoints", "0.5,0", "--trials", "2",
                        "--max-steps", "150", "--out", str(tmp_path)])
    assert rc == 0
    result = json.loads((tmp_path / "navigate.json").read_text())
    assert result["skills"] is True and result["trials"] == 2
    # 0.5 m straight ahead at about 1 m/s: both trials reach it well within the 1.5 s.
    assert result["reach_rate"] == 1.0 and result["waypoints"][0]["time_s"]["mean"] < 1.4


def test_paper_command_snaps_to_walk_straight_or_turn_on_the_spot():
    snapped = lambda c: np.asarray(navigate.paper_command(jnp.asarray(c, jnp.float32), GAINS))
    np.testing.assert_allclose(snapped([0.7, 0.0, 0.3]), [0.7, 0.0, 0.0])  # ahead: walk at V_x^
    np.testing.assert_allclose(snapped([0.1, 0.0, 0.6]), [0.0, 0.0, 1.0])  # left: turn_ccw at w_max
    np.testing.assert_allclose(snapped([0.0, 0.0, -0.2]), [0.0, 0.0, -1.0])  # right: turn_cw
    np.testing.assert_allclose(snapped([0.0, 0.0, 0.0]), [0.0, 0.0, 0.0])  # all reached: stand


def test_cli_paper_commands_feed_the_snapped_command(tiny_policies, tmp_path):
    rc = navigate.main(["--checkpoint", str(tiny_policies["omni"]), "--waypoints", "0,1", "--trials", "2",
                        "--max-steps", "5", "--out", str(tmp_path), "--paper-commands"])
    assert rc == 0
    assert json.loads((tmp_path / "navigate.json").read_text())["paper_commands"] is True


def test_snapped_actor_hands_the_policy_the_paper_command():
    act = navigate.snapped_actor(lambda state, command: (state, command), GAINS)
    _, seen = act(None, jnp.asarray([0.2, 0.0, -0.9]))
    np.testing.assert_allclose(seen, [0.0, 0.0, -1.0])
