"""Reliability of the env layer: nothing non-finite escapes a diverged step, non-physical or
ignored options are refused naming the value, rendering and timing follow Gymnasium."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from dmloco_gym import rewards
from dmloco_gym.randomization import MAX_OBS_DELAY_STEPS, DomainRandomization
from dmloco_gym.robots import aliengo
from dmloco_gym.tasks import TransitionMixTask, VelocityTask
from dmloco_gym.wrappers import VectorFrameHistory


def _break_trunk(batch, robot: int) -> None:
    """Fault injection: a negative trunk mass (refused as an option) makes the robot's next step diverge
    with a non-finite state; its next reset rebuilds the model from the nominal one."""
    model = batch.models[robot]
    model.body_mass[model.body(aliengo.BASE_BODY).id] = -100.0


def _non_finite(value, path="") -> list[str]:
    """Where ``value`` (observation, info, nested dicts, object arrays of dicts) holds a NaN or inf."""
    if isinstance(value, dict):
        return [bad for key, item in value.items() for bad in _non_finite(item, f"{path}/{key}")]
    array = np.asarray(value)
    if array.dtype == object:
        return [
            bad
            for i, item in enumerate(array.ravel())
            if isinstance(item, dict)
            for bad in _non_finite(item, f"{path}[{i}]")
        ]
    if array.dtype.kind in "fc" and not np.isfinite(array).all():
        return [path]
    return []


def _vector_env(autoreset_mode, **options):
    return gym.make_vec(
        "DMLoco-Trot-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        autoreset_mode=autoreset_mode,
        num_threads=1,
        reward="gait",
        privileged_obs=True,
        **options,
    )


def test_diverged_step_of_a_single_env_reports_only_finite_values():
    env = gym.make("DMLoco-Trot-v0", reward="gait", privileged_obs=True)
    env.reset(seed=0)
    _break_trunk(env.unwrapped.batch, 0)
    obs, reward, terminated, truncated, info = env.step(np.zeros(12))
    assert terminated and info["termination_reason"] == "diverged: non-finite simulation state"
    assert np.isfinite(reward)
    assert _non_finite(obs) == [] and _non_finite(info) == []
    assert env.observation_space.contains(obs)
    assert reward == pytest.approx(sum(v for k, v in info.items() if k.startswith("reward_")))


@pytest.mark.parametrize("autoreset_mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_diverged_robot_of_a_vector_env_reports_only_finite_values(autoreset_mode):
    env = VectorFrameHistory(_vector_env(autoreset_mode), history_length=3)
    clean = VectorFrameHistory(_vector_env(autoreset_mode), history_length=3)
    env.reset(seed=0)
    clean.reset(seed=0)
    _break_trunk(env.unwrapped.batch, 1)
    for step in range(3):  # the diverged step, then the autoreset (NEXT_STEP) and a normal step
        obs, reward, terminated, _, info = env.step(np.zeros((2, 12)))
        clean_obs, clean_reward, *_ = clean.step(np.zeros((2, 12)))
        if step == 0:  # SAME_STEP: the info row is the new episode's, the diverged one is final_info
            ended = info["final_info"] if autoreset_mode == AutoresetMode.SAME_STEP else info
            assert terminated[1] and ended["termination_reason"][1] == "diverged: non-finite simulation state"
        assert np.isfinite(reward).all()
        assert _non_finite(obs) == [] and _non_finite(info) == []
        # the healthy robot is measured exactly as in a run without the fault
        np.testing.assert_array_equal(obs["state"][0], clean_obs["state"][0])
        assert reward[0] == clean_reward[0]


def test_overflowing_reward_is_a_divergence(monkeypatch):
    # a finite but exploding state could overflow a term; that robot is a diverged one too
    def exploding(q):
        return np.where((np.arange(q.num_envs) == 0) & q.qvel.any(axis=1), np.inf, 1.0)

    monkeypatch.setitem(rewards.REWARD_TERMS, "survival", exploding)
    env = _vector_env(AutoresetMode.NEXT_STEP)
    env.reset(seed=0)
    obs, reward, terminated, _, info = env.step(np.zeros((2, 12)))
    assert list(terminated) == [True, False]
    assert info["termination_reason"][0] == "diverged: non-finite simulation state"
    assert np.isfinite(reward).all() and _non_finite(info) == [] and _non_finite(obs) == []


@pytest.mark.parametrize(
    "ranges, message",
    [
        ({"friction": (-0.1, 0.5)}, r"friction=\(-0.1, 0.5\) must not go below 0"),
        ({"kp_factor": (-1.0, 1.0)}, "kp_factor"),
        ({"motor_strength": (-0.5, 1.0)}, "motor_strength"),
        ({"action_delay": (-0.01, 0.0)}, "action_delay"),
        ({"obs_noise": (-1.0, 0.0)}, "obs_noise"),
        ({"obs_delay": (-1.0, 0.0)}, "obs_delay"),
        (
            {"obs_delay": (1e6, 1e6)},
            f"obs_delay up to 1000000.0 control steps exceeds the supported {MAX_OBS_DELAY_STEPS}",
        ),
        ({"friction": ("0.5", 1.0)}, "friction=.*must be a \\(low, high\\) pair of numbers"),
        ({"added_mass": 3.0}, "added_mass=3.0 must be a \\(low, high\\) pair"),
    ],
)
def test_non_physical_randomization_is_refused_naming_the_field(ranges, message):
    with pytest.raises(ValueError, match=message):
        DomainRandomization(**ranges)


@pytest.mark.parametrize("randomize", [True, False])
def test_negative_total_mass_is_refused_when_the_env_is_made(randomize):
    ranges = DomainRandomization(added_mass=(-30.0, -30.0))  # the model's trunk weighs about 13 kg
    with pytest.raises(ValueError, match=r"added_mass=\(-30.0, -30.0\) would give the .* kg trunk a mass of"):
        gym.make("DMLoco-Trot-v0", reward="gait", randomization=ranges, randomize=randomize)


def test_randomization_must_be_a_domain_randomization():
    with pytest.raises(TypeError, match=r"randomization=\{'friction': \(0.5, 1.0\)\} must be a DomainRandomization"):
        gym.make("DMLoco-Trot-v0", randomization={"friction": (0.5, 1.0)})


def test_largest_supported_observation_delay_runs():
    ranges = DomainRandomization(obs_delay=(MAX_OBS_DELAY_STEPS, MAX_OBS_DELAY_STEPS))
    env = gym.make("DMLoco-Trot-v0", randomization=ranges)
    first, _ = env.reset(seed=0)
    obs, *_ = env.step(np.zeros(12))
    np.testing.assert_array_equal(obs["state"], first["state"])  # still the lagged first frame
    assert env.unwrapped.batch._obs_history.shape[1] == MAX_OBS_DELAY_STEPS + 1


@pytest.mark.parametrize(
    "env_id, options, error, message",
    [
        ("DMLoco-MultiGait-v0", {"gait": "bound"}, ValueError, "gait='bound' is ignored by the 'multigait' task"),
        ("DMLoco-Transition-v0", {"gait": "trot"}, ValueError, "gait='trot' is ignored by the 'transition' task"),
        ("DMLoco-Transition-v0", {"command_sampling": "uniform"}, ValueError, "command_sampling='uniform' is ignored"),
        ("DMLoco-Transition-v0", {"resample_interval": 2.0}, ValueError, "resample_interval=2.0 is ignored"),
        ("DMLoco-Trot-v0", {"switch_time": 2.0}, ValueError, "switch_time=2.0 is ignored by the 'velocity' task"),
        ("DMLoco-Transition-v0", {"switch_time": -1}, ValueError, "switch_time=-1 must be positive"),
        ("DMLoco-Transition-v0", {"switch_time": float("inf")}, ValueError, "switch_time=inf must be positive, finite"),
        ("DMLoco-Trot-v0", {"resample_interval": float("inf")}, ValueError, "resample_interval=inf"),
        ("DMLoco-Trot-v0", {"randomize": "no"}, TypeError, "randomize='no' must be True or False"),
        ("DMLoco-Trot-v0", {"privileged_obs": 1}, TypeError, "privileged_obs=1 must be True or False"),
        ("DMLoco-Trot-v0", {"kp": "40"}, TypeError, "kp='40' must be a number"),
        ("DMLoco-Trot-v0", {"initial_phase": "0"}, TypeError, "initial_phase='0' must be a number"),
        ("DMLoco-Trot-v0", {"reward_scales": {"survival": "1"}}, TypeError, r"reward_scales\['survival'\]='1'"),
        ("DMLoco-Trot-v0", {"task": "gallop"}, ValueError, "unknown task 'gallop'"),
        ("DMLoco-Trot-v0", {"task": VelocityTask(gait="pace")}, ValueError, "gait='trot' is ignored by a Task object"),
    ],
)
def test_ignored_or_mistyped_options_are_refused(env_id, options, error, message):
    with pytest.raises(error, match=message):
        gym.make(env_id, **options)
    with pytest.raises(error, match=message):
        gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point", **options)


def test_options_a_task_reads_still_work():
    multigait = gym.make("DMLoco-MultiGait-v0", command_sampling="single_axis", resample_interval=2.0).unwrapped
    assert multigait.config.gait is None and multigait.batch.task.resample_interval == 2.0
    assert gym.make("DMLoco-Trot-v0").unwrapped.config.gait == "trot"
    assert gym.make("DMLoco-Transition-v0").unwrapped.batch.task.switch_time == 5.0
    assert gym.make("DMLoco-Transition-v0", switch_time=2.0).unwrapped.batch.task.switch_time == 2.0
    config = gym.make("DMLoco-Trot-v0", randomize=np.bool_(False), kp=np.float32(40)).unwrapped.config
    assert config.episode_randomization == DomainRandomization.nominal() and config.kp == 40.0


@pytest.mark.parametrize(
    "env_id, options, message",
    [
        (
            "DMLoco-Trot-v0",
            {"comand": (0.5, 0.0, 0.0)},
            r"unknown reset option\(s\) \['comand'\] for the 'velocity' task",
        ),
        ("DMLoco-MultiGait-v0", {"pair": ("trot", "bound")}, r"\['pair'\] for the 'multigait' task"),
        (
            "DMLoco-Transition-v0",
            {"gait": "trot"},
            r"\['gait'\] for the 'transition' task; expected some of \['pair', 'speed'\]",
        ),
        ("DMLoco-Transition-v0", {"command": (0.5, 0.0, 0.0)}, r"\['command'\] for the 'transition' task"),
    ],
)
def test_unknown_reset_options_raise_naming_the_key(env_id, options, message):
    with pytest.raises(ValueError, match=message):
        gym.make(env_id).reset(seed=0, options=options)
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", num_threads=1)
    with pytest.raises(ValueError, match=message):
        venv.reset(seed=0, options=options)


def test_a_task_object_reads_no_reset_options():
    env = gym.make("DMLoco-MultiGait-v0", task=TransitionMixTask())
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['gait'\] for the 'transition-mix' task"):
        env.reset(seed=0, options={"gait": "trot"})


def test_a_bad_reset_option_of_one_robot_resets_no_robot():
    venv = gym.make_vec("DMLoco-Trot-v0", num_envs=3, vectorization_mode="vector_entry_point", num_threads=1)
    venv.reset(seed=0)
    for _ in range(2):
        venv.step(np.zeros((3, 12)))
    commands = np.array([[0.1, 0.0, 0.0], [0.2, 0.0, 0.0], [3.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match=r"vx=3.0 is outside"):
        venv.reset(options={"command": commands})
    assert list(venv.unwrapped.batch.step_count) == [2, 2, 2]


def test_render_without_render_mode_warns_as_gymnasium_does():
    env = gym.make("DMLoco-Trot-v0")
    env.reset(seed=0)
    with pytest.warns(
        UserWarning, match=r'without specifying any render mode.*gym.make\("DMLoco-Trot-v0", render_mode="rgb_array"\)'
    ):
        assert env.render() is None
    venv = gym.make_vec("DMLoco-Trot-v0", num_envs=1, vectorization_mode="vector_entry_point")
    with pytest.warns(UserWarning, match=r"without specifying any render mode.*gym.make_vec"):
        assert venv.render() is None


def test_envs_expose_their_control_period():
    env = gym.make("DMLoco-Trot-v0")
    venv = gym.make_vec("DMLoco-Trot-v0", num_envs=1, vectorization_mode="vector_entry_point")
    assert env.unwrapped.dt == venv.unwrapped.dt == aliengo.CONTROL_DT == 0.02
    assert env.unwrapped.dt == 1 / env.metadata["render_fps"]


def test_numpy_integer_seeds_equal_python_ones():
    env = gym.make("DMLoco-MultiGait-v0")
    a, _ = env.reset(seed=np.int64(3))
    b, _ = env.reset(seed=3)
    np.testing.assert_array_equal(a["state"], b["state"])
    np.testing.assert_array_equal(a["goal"], b["goal"])
    with pytest.raises(ValueError, match="seed=-1 must be a non-negative integer"):
        env.reset(seed=-1)
    with pytest.raises(TypeError, match="seed=1.5 must be an integer or None"):
        env.reset(seed=1.5)
