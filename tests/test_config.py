"""a1_brax/config.py and schema.py: loading, validation, CLI overrides, immutability, round trip."""

from __future__ import annotations

import dataclasses
import json

import pytest

from a1_brax.config import (
    PAPER_TASKS,
    TASKS,
    Config,
    ConfigError,
    available_profiles,
    available_tasks,
    config_from_dict,
    load_config,
    paper_tasks,
    with_overrides,
)

# What configs/<task>.toml promise (the paper's section 4 and docs/DESIGN.md's readings).
EXPECTED_TASKS = {
    "forward": ("linear", 1.0),
    "backward": ("linear", -1.0),
    "forward_speed": ("speed", 1.0),
    "turn_ccw": ("turn", 1.0),
    "turn_cw": ("turn", -1.0),
    "omni": ("omni", 1.0),
}


def test_available_tasks_are_the_five_paper_tasks_and_omni():
    assert set(available_tasks()) == set(EXPECTED_TASKS)
    assert set(PAPER_TASKS) == set(EXPECTED_TASKS) - {"omni"}


@pytest.mark.parametrize("task", TASKS)
def test_every_task_loads(task):
    cfg = load_config(task)
    assert isinstance(cfg, Config)
    kind, direction = EXPECTED_TASKS[task]
    assert cfg.task.name == task
    assert cfg.task.kind == kind
    assert cfg.task.direction == direction
    assert cfg.task.desired_speed > 0
    # Paper values shared by all tasks.
    assert cfg.env.episode_length == 3500
    assert cfg.env.num_worlds == 100
    assert cfg.env.substeps * cfg.env.sim_dt == pytest.approx(cfg.env.ctrl_dt)


def test_speed_task_has_a_speed_range():
    cfg = load_config("forward_speed")
    low, high = cfg.task.speed_range
    assert 0.0 <= low < high


@pytest.mark.parametrize("profile", available_profiles())
def test_every_profile_loads(profile):
    cfg = load_config("forward", profile=profile)
    assert isinstance(cfg, Config)


def test_fast_peaked_is_fast_with_the_peaked_velocity_term():
    """The fast profile with `--set task.velocity_shape=peaked`, nothing else (docs/RESULTS.md,
    "The fast profiles on a GPU")."""
    fast = load_config("turn_ccw", profile="fast", overrides={"task.velocity_shape": "peaked"})
    assert load_config("turn_ccw", profile="fast-peaked") == fast
    assert load_config("turn_ccw", profile="fast").task.velocity_shape == "capped"


def test_profile_overrides_base():
    base = load_config("forward")
    cpu = load_config("forward", profile="cpu")
    assert "cpu" in available_profiles()
    assert cpu.env.num_worlds == 32 != base.env.num_worlds
    assert cpu.ppo.hidden_sizes == (128, 128)


def test_unknown_profile():
    with pytest.raises(ConfigError, match="nope_profile"):
        load_config("forward", profile="nope_profile")


def test_bad_task_name_lists_valid_tasks():
    with pytest.raises(ConfigError) as err:
        load_config("run_sideways")
    msg = str(err.value)
    assert "run_sideways" in msg
    for task in TASKS:
        assert task in msg


def test_unknown_key_is_named():
    with pytest.raises(ConfigError, match=r"env\.nope"):
        load_config("forward", {"env.nope": 1})


def test_unknown_section_is_named():
    with pytest.raises(ConfigError, match="nosuchsection"):
        load_config("forward", {"nosuchsection.x": 1})


def test_section_given_a_value():
    with pytest.raises(ConfigError, match=r"env\.obs_noise"):
        load_config("forward", {"env.obs_noise": 1.0})


def test_bad_allowed_value_lists_allowed_values():
    with pytest.raises(ConfigError) as err:
        load_config("forward", {"curriculum.schedule": "cubic"})
    msg = str(err.value)
    assert "curriculum.schedule" in msg and "cubic" in msg
    for allowed in ("linear", "power", "constant"):
        assert allowed in msg
    with pytest.raises(ConfigError, match=r"ppo\.adam_moments.*'carry', 'reset'"):
        load_config("forward", {"ppo.adam_moments": "zero"})
    with pytest.raises(ConfigError, match=r"env\.impl.*'jax', 'warp'"):
        load_config("forward", {"env.impl": "cuda"})


def test_bad_direction():
    with pytest.raises(ConfigError, match=r"task\.direction"):
        load_config("forward", {"task.direction": 0.5})


@pytest.mark.parametrize(
    "key, value, words",
    [
        ("env.num_worlds", 1.5, "integer"),
        ("env.num_worlds", True, "integer"),
        ("randomization.enabled", 1, "true or false"),
        ("curriculum.schedule", 3, "string"),
        ("env.kp", "stiff", "number"),
        ("randomization.friction_range", 0.5, "list"),
        ("randomization.friction_range", [0.5, 1.0, 2.0], "2 entries"),
    ],
)
def test_wrong_type(key, value, words):
    with pytest.raises(ConfigError) as err:
        load_config("forward", {key: value})
    assert key in str(err.value)
    assert words in str(err.value)


@pytest.mark.parametrize(
    "overrides, key",
    [
        ({"env.num_worlds": 0}, "env.num_worlds"),
        ({"ppo.gamma": 1.5}, "ppo.gamma"),
        ({"env.sim_dt": 0.003}, "env.ctrl_dt"),  # 0.01 is not a whole multiple of 0.003
        ({"randomization.push_duration": 0.02}, "randomization.push_duration"),  # > ctrl_dt
        ({"ppo.num_minibatches": 7}, "ppo.num_minibatches"),  # 100 * 128 % 7 != 0
        ({"task.desired_speed": 0.0}, "task.desired_speed"),
        ({"env.kp": -5.0}, "env.kp"),
        ({"env.kd": -0.1}, "env.kd"),
        ({"env.obs_scale.joint_vel": 0.0}, "env.obs_scale.joint_vel"),  # a divisor
        ({"env.obs_noise.lin_vel": -0.05}, "env.obs_noise.lin_vel"),
        ({"ppo.clip_epsilon": -1.0}, "ppo.clip_epsilon"),
        ({"ppo.max_grad_norm": -1.0}, "ppo.max_grad_norm"),
        ({"ppo.lr_factor": 1.0}, "ppo.lr_factor"),  # eq. (1) would never move the rate
        ({"ppo.lr_min": 1.0, "ppo.lr_max": 1e-6}, "ppo.lr_min"),  # inverted bounds
        ({"ppo.learning_rate": 0.1}, "ppo.learning_rate"),  # above lr_max (1e-2)
        ({"randomization.push_force": -1.0}, "randomization.push_force"),
        ({"ppo.init_log_std": float("nan")}, "ppo.init_log_std"),  # NaN passes every comparison
        ({"env.kp": float("inf")}, "env.kp"),
        ({"task.tracking_floor": [1.0, float("nan")]}, "task.tracking_floor"),
        ({"randomization.friction_range": [-1.0, 0.5]}, "randomization.friction_range"),
        ({"randomization.friction_range": [1.25, 0.5]}, "randomization.friction_range"),
        ({"randomization.motor_strength_range": [-1.0, 0.0]}, "randomization.motor_strength_range"),
        ({"ppo.hidden_sizes": [-5, 3]}, "ppo.hidden_sizes"),
        ({"ppo.hidden_sizes": [0]}, "ppo.hidden_sizes"),
        ({"train.checkpoint_every": 10}, "train.checkpoint_every"),  # not a multiple of updates_per_call (50)
        ({"task.name": "nonsense"}, "task.name"),
        ({"ppo.network_dtype": "float16"}, "ppo.network_dtype"),
        # the ranges beyond the paper: [] or [low, high], ordered, non-negative, with their own lows
        ({"randomization.mass_scale_range": [1.1, 0.9]}, "randomization.mass_scale_range"),
        ({"randomization.mass_scale_range": [0.0, 1.1]}, "randomization.mass_scale_range"),
        ({"randomization.mass_scale_range": [0.9]}, "randomization.mass_scale_range"),
        ({"randomization.mass_scale_range": [0.9, float("inf")]}, "randomization.mass_scale_range"),
        ({"randomization.link_com_range": -0.001}, "randomization.link_com_range"),
        ({"randomization.joint_damping_range": [-0.1, 1.0]}, "randomization.joint_damping_range"),
        ({"randomization.joint_frictionloss_range": [0.0, 0.4]}, "randomization.joint_frictionloss_range"),
        ({"randomization.joint_armature_range": [0.02, 0.01]}, "randomization.joint_armature_range"),
        ({"randomization.kp_scale_range": [-0.8, 1.2]}, "randomization.kp_scale_range"),
        ({"randomization.kd_scale_range": [1.2, 0.8]}, "randomization.kd_scale_range"),
        ({"randomization.latency_range": [0.0, 0.0075]}, "randomization.latency_range"),  # 1.5 substeps
        ({"randomization.latency_range": [0.0, 0.015]}, "randomization.latency_range"),  # > ctrl_dt
        ({"randomization.latency_range": [-0.005, 0.005]}, "randomization.latency_range"),
        ({"randomization.contact_timeconst_range": [0.005, 0.03]}, "randomization.contact_timeconst_range"),  # < 2 sim_dt
        ({"randomization.contact_solimp_range": [[0.9, 0.95, 0.001]]}, "randomization.contact_solimp_range"),
        ({"randomization.contact_solimp_range": [[0.9, 0.95, 0.001], [0.0, 1.0, 0.03]]},
         "randomization.contact_solimp_range"),
        ({"randomization.contact_solimp_range": [[0.9, 1.5, 0.001], [0.1, 1.0, 0.03]]},
         "randomization.contact_solimp_range"),
        ({"randomization.contact_solimp_range": [[0.9, 0.95, 0.0], [0.1, 1.0, 0.03]]},
         "randomization.contact_solimp_range"),
    ],
)
def test_value_checks(overrides, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config("forward", overrides)


def test_a_ppo_run_is_not_held_to_the_distillation_batch():
    # distill.num_minibatches (4) does not divide 2 x 3, which matters only to a1_brax.distill
    cfg = load_config("forward", {"env.num_worlds": 2, "train.rollout_steps": 3, "ppo.num_minibatches": 1})
    assert cfg.distill.num_minibatches == 4


def test_saved_configs_read_past_the_removed_tracking_options():
    """A saved config (a shipped policy's, say) still holds the removed omni kernel keys with the
    one behaviour that remains, and reads back; one made with another kernel is refused."""
    saved = load_config("omni").to_dict()
    saved["task"].update(tracking_kernel="linear", tracking_combine="mean", tracking_sigma_sq=0.25)
    assert config_from_dict(saved) == load_config("omni")
    saved["task"]["tracking_combine"] = "product"
    with pytest.raises(ConfigError, match="'task.tracking_combine' = 'product': that option was removed"):
        config_from_dict(saved)


def test_paper_tasks_come_from_their_config_files():
    assert [t.name for t in paper_tasks()] == ["forward", "forward_speed", "backward", "turn_cw", "turn_ccw"]
    for task in paper_tasks():
        assert task == load_config(task.name).task


def test_omni_task_keys():
    task = load_config("omni").task
    assert (task.resample_every, task.paper_command_prob, task.tracking_floor) == (500, 0.5, (0.5, 1.0))
    assert task.command_ranges.vx == (-1.0, 1.0) and task.command_ranges.vy == (-0.5, 0.5)
    assert task.command_ranges.wz == (-1.2, 1.2) and task.command_obs == "auto"
    for name in PAPER_TASKS:  # the paper tasks keep one command per episode
        paper = load_config(name).task
        assert paper.resample_every == 0 and paper.command_obs == "auto"
    assert load_config("omni", profile="fast").task == task


@pytest.mark.parametrize(
    "key, value, words",
    [
        ("task.kind", "strafe", "'linear', 'speed', 'turn', 'omni'"),
        ("task.command_obs", "scalar", "'auto', 'vector'"),
        ("task.resample_every", -1, ">= 0"),
        ("task.resample_every", 2.5, "integer"),
        ("task.paper_command_prob", 1.5, "[0, 1]"),
        ("task.tracking_sigma_sq", 0.25, "unknown config key 'task.tracking_sigma_sq'"),
        ("task.tracking_kernel", "gaussian", "unknown config key 'task.tracking_kernel'"),
        ("task.tracking_combine", "product", "unknown config key 'task.tracking_combine'"),
        ("ppo.critic_learning_rate", -1e-3, ">= 0"),
        ("train.critic_warmup_updates", -1, ">= 0"),
        ("task.tracking_floor", [0.5, 0.0], "both > 0"),
        ("task.command_ranges.vx", [1.0, -1.0], "low <= high"),
        ("task.command_ranges.wz", 1.2, "list"),
        ("task.command_ranges.vy", [0.1, 0.2, 0.3], "2 entries"),
        ("task.command_ranges.vz", [0.0, 1.0], "allowed: vx, vy, wz"),
    ],
)
def test_omni_keys_are_validated(key, value, words):
    with pytest.raises(ConfigError) as err:
        load_config("omni", {key: value})
    assert key in str(err.value) and words in str(err.value)


def test_a_fixed_axis_is_allowed():
    assert load_config("omni", {"task.command_ranges.vy": [0.0, 0.0]}).task.command_ranges.vy == (0.0, 0.0)


def test_speed_range_checked_for_speed_task():
    with pytest.raises(ConfigError, match=r"task\.speed_range"):
        load_config("forward_speed", {"task.speed_range": [1.0, 0.5]})


def test_cli_string_overrides_parse():
    cfg = load_config(
        "forward",
        {
            "env.num_worlds": "4096",
            "env.kp": "55.5",
            "randomization.enabled": "false",
            "ppo.hidden_sizes": "[64, 32]",
            "curriculum.schedule": "power",  # not a TOML value: kept as a string
            "randomization.friction_range": "[0.6, 1.0]",
        },
    )
    assert cfg.env.num_worlds == 4096 and type(cfg.env.num_worlds) is int
    assert cfg.env.kp == 55.5 and type(cfg.env.kp) is float
    assert cfg.randomization.enabled is False
    assert cfg.ppo.hidden_sizes == (64, 32)
    assert cfg.curriculum.schedule == "power"
    assert cfg.randomization.friction_range == (0.6, 1.0)


def test_int_accepted_for_float():
    cfg = load_config("forward", {"env.kp": 50})
    assert cfg.env.kp == 50.0 and type(cfg.env.kp) is float


def test_overrides_do_not_touch_other_keys():
    base = load_config("forward")
    cfg = load_config("forward", {"env.num_worlds": 8})
    assert cfg.env.num_worlds == 8
    assert dataclasses.replace(cfg.env, num_worlds=base.env.num_worlds) == base.env
    assert cfg.reward == base.reward and cfg.ppo == base.ppo


def test_config_is_frozen():
    cfg = load_config("forward")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.env.num_worlds = 3  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.env = None  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.env.obs_noise.joint_vel = 0.0  # type: ignore[misc]
    hash(cfg.env)  # frozen dataclasses of hashable fields are hashable (used as a cache key)


@pytest.mark.parametrize("task", TASKS)
def test_round_trip(task):
    cfg = load_config(task, {"env.num_worlds": 8, "ppo.hidden_sizes": [32, 16]})
    assert config_from_dict(cfg.to_dict()) == cfg
    # As saved in a run dir: through JSON, where tuples become lists.
    assert config_from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def test_config_from_dict_validates():
    data = load_config("forward").to_dict()
    data["curriculum"]["schedule"] = "cubic"
    with pytest.raises(ConfigError, match="curriculum.schedule"):
        config_from_dict(data)
    data = load_config("forward").to_dict()
    data["env"]["bogus"] = 1
    with pytest.raises(ConfigError, match=r"env\.bogus"):
        config_from_dict(data)


def test_reward_coefficients_are_table_1():
    # Table 1 of the paper, typed from the paper.
    table1 = dict(
        velocity=1.25, transverse_rotation=-0.9, torso_height=-1.0, torque=-0.0005,
        joint_speed=-0.0015, slip=-0.1, work=-0.125, ground_impact=-0.000015, z_acceleration=-2.0,
    )
    for task in TASKS:
        reward = dataclasses.asdict(load_config(task).reward)
        assert reward.pop("only_positive") is True  # trained on max(r, 0); reported unclipped
        assert reward == pytest.approx(table1)


def test_ppo_is_table_2():
    ppo = load_config("forward").ppo
    assert ppo.clip_epsilon == 0.2
    assert ppo.gamma == 0.998
    assert ppo.gae_lambda == 0.95
    assert ppo.value_loss_coef == 0.5
    assert ppo.entropy_coef == 0.0
    assert ppo.learning_rate == 0.0005
    assert ppo.max_grad_norm == 0.5
    assert ppo.kl_target == 0.01
    assert ppo.hidden_sizes == (512, 512)


def test_with_overrides():
    cfg = load_config("turn_cw")
    assert with_overrides(cfg, {}) is cfg
    new = with_overrides(cfg, {"env.num_worlds": "64", "curriculum.schedule": "power"})
    assert new.env.num_worlds == 64 and new.curriculum.schedule == "power"
    assert new.task == cfg.task and new.reward == cfg.reward
    assert cfg.env.num_worlds == 100  # the original is untouched
    with pytest.raises(ConfigError, match=r"env\.nope"):
        with_overrides(cfg, {"env.nope": 1})
    with pytest.raises(ConfigError, match="cubic"):
        with_overrides(cfg, {"curriculum.schedule": "cubic"})


def test_the_robust_randomisation_is_off_in_the_paper_configuration():
    rnd = load_config("forward", profile="paper").randomization
    assert rnd == load_config("forward").randomization
    off = ("mass_scale_range", "joint_damping_range", "joint_frictionloss_range", "joint_armature_range",
           "kp_scale_range", "kd_scale_range", "latency_range", "contact_timeconst_range",
           "contact_solimp_range")
    assert all(getattr(rnd, key) == () for key in off) and rnd.link_com_range == 0.0


def test_robust_profile_is_fast_with_the_robust_ranges():
    """`robust` extends `fast` (one profile a run) and changes only [randomization]'s new keys;
    the paper's ranges and pushes stay; its ranges are those docs/ROBUST.md gives."""
    fast, robust = load_config("turn_cw", profile="fast"), load_config("turn_cw", profile="robust")
    assert dataclasses.replace(robust, randomization=fast.randomization) == fast
    new, old = robust.randomization, fast.randomization
    paper_keys = ("enabled", "com_range", "friction_range", "motor_strength_range", "push_force",
                  "push_force_prob", "push_torque", "push_torque_prob", "push_duration",
                  "push_follows_curriculum")
    assert all(getattr(new, k) == getattr(old, k) for k in paper_keys)
    assert new.mass_scale_range == (0.9, 1.1) and new.link_com_range == 0.005
    assert new.joint_damping_range == (0.0, 2.5) and new.joint_frictionloss_range == (0.05, 0.4)
    assert new.joint_armature_range == (0.005, 0.02)
    assert new.kp_scale_range == new.kd_scale_range == (0.8, 1.2)
    assert new.latency_range == (0.0, 0.01) and new.contact_timeconst_range == (0.01, 0.03)
    assert new.contact_solimp_range == ((0.9, 0.95, 0.001), (0.015, 1.0, 0.031))
    # The ranges bracket both A1 models' values: MuJoCo's default contact (0.02 s, solimp
    # 0.9 0.95 0.001) and Menagerie's feet (solimp 0.015 1 0.031), damping 0.01 to 2.
    assert new.joint_damping_range[0] <= 0.01 and new.joint_damping_range[1] >= 2.0
    assert new.joint_frictionloss_range[0] <= 0.2 <= new.joint_frictionloss_range[1]
    assert new.joint_armature_range[0] <= 0.01 <= new.joint_armature_range[1]
    assert new.contact_timeconst_range[0] <= 0.02 <= new.contact_timeconst_range[1]
    # Saved with a run and read back, the nested solimp ends survive.
    assert config_from_dict(json.loads(json.dumps(robust.to_dict()))) == robust


def test_fast_long_is_the_fast_profile_with_twice_the_updates():
    fast, long = load_config("turn_cw", profile="fast"), load_config("turn_cw", profile="fast-long")
    assert long.train.num_updates == 2 * fast.train.num_updates == 800
    assert dataclasses.replace(long.train, num_updates=fast.train.num_updates) == fast.train
    assert (long.env, long.ppo, long.curriculum) == (fast.env, fast.ppo, fast.curriculum)


def test_a_profile_extending_itself_or_an_unknown_profile_is_named(tmp_path, monkeypatch):
    import a1_brax.config as config

    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "a.toml").write_text('extends = "b"\n')
    (tmp_path / "profiles" / "b.toml").write_text('extends = "a"\n')
    (tmp_path / "profiles" / "c.toml").write_text('extends = "nope"\n')
    monkeypatch.setattr(config, "CONFIG_DIR", tmp_path)
    with pytest.raises(ConfigError, match="a -> b -> a"):
        config._profile_layers("a")
    with pytest.raises(ConfigError, match="unknown profile 'nope'"):
        config._profile_layers("c")


def test_as_scored_keeps_the_policy_but_scores_with_the_paper_randomization_and_knee_rule():
    from a1_brax.config import as_scored
    trained = load_config("turn_cw", {"env.fall_on_knee_contact": False, "env.impl": "warp"}, profile="robust")
    scored = as_scored(trained)
    base = load_config("forward")
    assert scored.env.impl == "auto" == base.env.impl  # the evaluating machine's implementation
    assert trained.randomization.joint_damping_range  # the robust profile randomises damping
    assert scored.randomization == base.randomization and not scored.randomization.joint_damping_range
    assert scored.env.fall_on_knee_contact is True is base.env.fall_on_knee_contact
    assert (scored.task, scored.ppo, scored.env.num_worlds) == (trained.task, trained.ppo, trained.env.num_worlds)
