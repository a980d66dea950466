"""The native vector env against Gymnasium's ``SyncVectorEnv`` of single envs, in its corner cases:
reset masks, partial resets with seeds, info masks, SAME_STEP ``final_info``, ``set_goals``,
numpy seeds and render modes."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

N = 3
ENV_ID = "DMLoco-MultiGait-v0"


def _pair(autoreset_mode=AutoresetMode.NEXT_STEP, max_episode_steps=4):
    """(ours, Gymnasium's SyncVectorEnv) with the same robots and time limit."""
    kwargs = {"num_envs": N, "max_episode_steps": max_episode_steps}
    ours = gym.make_vec(
        ENV_ID, vectorization_mode="vector_entry_point", autoreset_mode=autoreset_mode, num_threads=1, **kwargs
    )
    sync = gym.make_vec(ENV_ID, vectorization_mode="sync", vector_kwargs={"autoreset_mode": autoreset_mode}, **kwargs)
    return ours, sync


def _assert_infos_match(ours: dict, theirs: dict, path: str = "info") -> None:
    """Same keys and masks; equal values wherever the mask is set. A key no robot reports may stay
    in ours with an all-False mask (Gymnasium leaves it out)."""
    for key in sorted(set(ours) | set(theirs)):
        if key.startswith("_"):
            continue
        if key not in theirs:
            assert not ours[f"_{key}"].any(), f"{path}/{key} is reported only by ours"
            continue
        assert key in ours, f"{path}/{key} is missing"
        mask = theirs[f"_{key}"]
        np.testing.assert_array_equal(ours[f"_{key}"], mask, err_msg=f"{path}/_{key}")
        if isinstance(theirs[key], dict):
            _assert_infos_match(ours[key], theirs[key], f"{path}/{key}")
        elif key == "final_obs":
            for i in np.flatnonzero(mask):
                for name, value in theirs[key][i].items():
                    np.testing.assert_array_equal(ours[key][i][name], value, err_msg=f"{path}/{key}[{i}]/{name}")
        else:
            ours_values, their_values = np.asarray(ours[key]), np.asarray(theirs[key])
            for i in np.flatnonzero(mask):
                np.testing.assert_array_equal(ours_values[i], their_values[i], err_msg=f"{path}/{key}[{i}]")


def _run_both(ours, sync, steps, actions=None):
    actions = np.zeros((steps, N, 12)) if actions is None else actions
    for t in range(steps):
        ours_out, sync_out = ours.step(actions[t]), sync.step(actions[t])
        for name, a, b in zip(("obs", "reward", "terminated", "truncated"), ours_out[:4], sync_out[:4]):
            if name == "obs":
                for key in b:
                    np.testing.assert_array_equal(a[key], b[key], err_msg=f"step {t} obs/{key}")
            else:
                np.testing.assert_array_equal(a, b, err_msg=f"step {t} {name}")
        _assert_infos_match(ours_out[4], sync_out[4], f"step {t} info")


@pytest.mark.parametrize(
    "mask, error",
    [
        ([True, False, True], TypeError),  # not a numpy array
        (np.ones(N + 1, dtype=bool), ValueError),  # wrong shape
        (np.ones(N, dtype=np.int64), TypeError),  # not bool
        (np.zeros(N, dtype=bool), ValueError),  # nothing to reset
    ],
)
def test_reset_mask_is_validated_as_sync_vector_env_does(mask, error):
    ours, sync = _pair()
    for env in (ours, sync):
        env.reset(seed=0)
        with pytest.raises(error, match="reset_mask"):
            env.reset(options={"reset_mask": mask})


@pytest.mark.parametrize("autoreset_mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_steps_and_infos_equal_sync_vector_env(autoreset_mode):
    ours, sync = _pair(autoreset_mode)
    actions = np.random.default_rng(1).uniform(-0.5, 0.5, size=(10, N, 12))
    ours_obs, ours_info = ours.reset(seed=5)
    sync_obs, sync_info = sync.reset(seed=5)
    np.testing.assert_array_equal(ours_obs["state"], sync_obs["state"])
    _assert_infos_match(ours_info, sync_info, "reset info")
    _run_both(ours, sync, 10, actions)  # two episodes of 4 steps, their autoresets included


def test_same_step_final_info_is_a_batched_dict_with_masks():
    ours, _ = _pair(AutoresetMode.SAME_STEP, max_episode_steps=2)
    ours.reset(seed=0)
    ours.step(np.zeros((N, 12)))
    *_, truncated, info = ours.step(np.zeros((N, 12)))
    assert truncated.all()
    final_info = info["final_info"]
    assert isinstance(final_info, dict) and final_info["_step"].all()
    assert list(final_info["step"]) == [2] * N and isinstance(final_info["randomization"], dict)
    assert info["final_obs"].dtype == object and info["final_obs"][0]["state"].shape == (42,)
    assert (info["step"] == 0).all() and not info["_reward_survival"].any()


def test_partial_reset_with_a_seed_reseeds_only_the_reset_robots():
    ours, sync = _pair(AutoresetMode.NEXT_STEP, max_episode_steps=3)
    ours.reset(seed=0)
    sync.reset(seed=0)
    mask = np.array([True, False, False])
    ours_obs, ours_info = ours.reset(seed=100, options={"reset_mask": mask})
    sync_obs, sync_info = sync.reset(seed=100, options={"reset_mask": mask})
    np.testing.assert_array_equal(ours_obs["goal"], sync_obs["goal"])
    _run_both(ours, sync, 8)  # robots 1 and 2 autoreset from their own, unreseeded generators
    _assert_infos_match(ours_info, sync_info, "partial reset info")
    assert list(ours_info["_command"]) == list(mask)


def test_info_masks_are_fresh_arrays():
    ours, _ = _pair()
    _, info = ours.reset(seed=0)
    *_, info = ours.step(np.zeros((N, 12)))
    info["_step"][:] = False  # a user editing one mask changes nothing else
    ours.step(np.zeros((N, 12)))
    _, fresh = ours.reset()
    assert (ours.unwrapped.batch.step_count == 0).all(), "the reset skipped robots"
    assert (fresh["step"] == 0).all() and fresh["_step"].all() and info["_command"].all()
    assert fresh["_step"] is not fresh["_command"]


def test_set_goals_validates_every_row_before_changing_any():
    ours, _ = _pair()
    ours.reset(seed=0)
    batch = ours.unwrapped.batch
    before = (batch.command.copy(), batch.gait.copy())
    commands = np.array([[0.5, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.0, 0.1]])
    bad_calls = [
        ((commands, ["trot", "pace", "gallop"]), {}, "unknown gait 'gallop'"),
        ((np.array([[0.1, 0, 0], [2.0, 0, 0]]), ["trot", "pace"]), {"indices": [0, 1]}, "vx=2.0 is outside"),
        ((commands[:2], ["trot", "pace"]), {"indices": [0, 3]}, "robot index 3 is outside 0..2"),
        ((commands[:2].ravel(), ["trot", "pace"]), {"indices": [0, 1]}, r"commands of shape \(6,\)"),
    ]
    for args, kwargs, message in bad_calls:
        with pytest.raises(ValueError, match=message):
            ours.unwrapped.set_goals(*args, **kwargs)
        np.testing.assert_array_equal(batch.command, before[0], err_msg=message)
        np.testing.assert_array_equal(batch.gait, before[1], err_msg=message)
    ours.unwrapped.set_goals(commands, ["trot", "pace", "pronk"])
    np.testing.assert_array_equal(batch.command, commands)
    assert list(batch.gait) == [0, 2, 3]


def test_numpy_integer_seeds_work():
    ours, _ = _pair()
    a, _ = ours.reset(seed=np.int64(3))
    b, _ = ours.reset(seed=3)
    c, _ = ours.reset(seed=[np.int64(3), 4, np.uint8(5)])
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
        np.testing.assert_array_equal(a[key], c[key])
    with pytest.raises(TypeError, match="seed=2.5 must be an int"):
        ours.reset(seed=2.5)
    with pytest.raises(ValueError, match=r"seed\[1\]=-4 must be a non-negative integer"):
        ours.reset(seed=[1, -4, 2])


@pytest.mark.parametrize("render_mode", ["human", "rgb"])
def test_unsupported_render_modes_are_refused(render_mode):
    with pytest.raises(ValueError, match=f"render_mode='{render_mode}' is not one of \\['rgb_array'\\]"):
        gym.make_vec(ENV_ID, num_envs=1, vectorization_mode="vector_entry_point", render_mode=render_mode)
