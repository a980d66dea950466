"""``dmloco finetune``'s run: exact resume, the exported policy equals the finetuned actor, shipping, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from dmloco_algos.cli import main
from dmloco_algos.diffusion.policy import DiffusionPolicy
from dmloco_algos.dppo.config import FinetuneConfig
from dmloco_algos.dppo.dppo import DPPO
from dmloco_algos.dppo.finetune import (
    CHECKPOINT,
    POLICY,
    build_model,
    export_policy,
    finetune,
    make_training_env,
    pretrained_diffusion_policy,
    read_progress,
)

TINY = dict(
    num_envs=2,
    n_steps=4,
    batch_size=16,
    n_epochs=1,
    n_critic_warmup_itr=1,
    eval_every=0,
    checkpoint_every=1,
    train_threads=1,
)


def _weights(path) -> dict[str, torch.Tensor]:
    return DiffusionPolicy.load_checkpoint(path).network.state_dict()


def test_a_killed_run_resumed_from_its_checkpoint_ends_exactly_like_an_uninterrupted_one(tmp_path):
    straight = finetune(FinetuneConfig(timesteps=24, **TINY), tmp_path / "straight", progress=False)
    finetune(FinetuneConfig(timesteps=16, **TINY), tmp_path / "killed", progress=False)
    resumed = finetune(FinetuneConfig(timesteps=24, **TINY), tmp_path / "killed", resume=True, progress=False)
    a, b = _weights(straight), _weights(resumed)
    assert all(torch.equal(a[key], b[key]) for key in a)
    rows = read_progress(tmp_path / "killed")
    assert [row["iteration"] for row in rows] == [0, 1, 2]
    assert json.loads((tmp_path / "killed" / "state.json").read_text())["timesteps"] == 24


def test_a_resumed_copy_of_a_run_logs_to_its_own_tensorboard_folder(tmp_path):
    import shutil

    finetune(FinetuneConfig(timesteps=8, **TINY), tmp_path / "original", progress=False)
    shutil.copytree(tmp_path / "original", tmp_path / "copy")
    before = sorted((tmp_path / "original" / "tb").rglob("events.out.tfevents.*"))
    finetune(FinetuneConfig(timesteps=16, **TINY), tmp_path / "copy", resume=True, progress=False)
    assert sorted((tmp_path / "original" / "tb").rglob("events.out.tfevents.*")) == before
    assert len(list((tmp_path / "copy" / "tb").rglob("events.out.tfevents.*"))) == len(before) + 1


def test_resume_refuses_a_changed_config(tmp_path):
    finetune(FinetuneConfig(timesteps=8, **TINY), tmp_path, progress=False)
    with pytest.raises(ValueError, match="learning_rate"):
        finetune(FinetuneConfig(timesteps=16, learning_rate=1e-3, **TINY), tmp_path, resume=True, progress=False)


def test_resume_refuses_a_start_policy_whose_weights_changed(tmp_path):
    import shutil

    from dmloco_algos.common.assets import ASSETS_DIR

    start = tmp_path / "start.pt"
    shutil.copy(ASSETS_DIR / "dmloco_pretrained.pt", start)
    finetune(FinetuneConfig(policy=str(start), timesteps=8, **TINY), tmp_path / "run", progress=False)
    shutil.copy(ASSETS_DIR / "dmloco_finetuned.pt", start)  # the same path, re-shipped with other weights
    with pytest.raises(ValueError, match="not the ones this run started from"):
        finetune(FinetuneConfig(policy=str(start), timesteps=16, **TINY), tmp_path / "run", resume=True, progress=False)


def test_the_exported_policy_acts_exactly_like_the_finetuned_actor_at_evaluation(tmp_path):
    finetune(FinetuneConfig(timesteps=8, **TINY), tmp_path, progress=False)
    model = DPPO.load(tmp_path / CHECKPOINT, device="cpu")
    exported = DiffusionPolicy.load_checkpoint(tmp_path / POLICY)
    rng = np.random.default_rng(0)
    obs = {
        "state": rng.normal(size=(5, 30, 42)).astype(np.float32),
        "goal": rng.normal(size=(5, 30, 7)).astype(np.float32),
    }
    ours, _ = model.predict(obs, deterministic=True)
    with torch.no_grad():
        theirs = exported.predict_action({k: torch.as_tensor(v) for k, v in obs.items()}, deterministic=True)
    theirs = theirs["action"][:, 0]
    np.testing.assert_array_equal(ours, theirs.numpy())
    assert (
        exported.sampler.sampler == "ddim" and exported.sampler.num_inference_steps == 5 and exported.sampler.eta == 0.0
    )


def test_export_refuses_a_policy_with_frozen_steps():
    pretrained = pretrained_diffusion_policy("dmloco-pretrained")
    config = FinetuneConfig(ft_denoising_steps=3, **TINY)
    model = build_model(config, make_training_env(config, 30), pretrained, tensorboard_log=None)
    with pytest.raises(ValueError, match="ft_denoising_steps=3"):
        export_policy(model, pretrained)


def test_cli_finetune_writes_a_policy_that_dmloco_evaluate_loads(tmp_path, capsys):
    run = tmp_path / "run"
    flags = [
        "--num-envs",
        "2",
        "--n-steps",
        "4",
        "--batch-size",
        "16",
        "--n-epochs",
        "1",
        "--eval-every",
        "0",
        "--train-threads",
        "1",
    ]
    assert main(["finetune", "--timesteps", "8", "--run-dir", str(run), "--no-progress", *flags]) == 0
    assert (run / POLICY).exists() and (run / "tb").is_dir()
    assert main(["evaluate", "--policy", str(run / POLICY), "--gait", "trot", "--episodes", "1"]) == 0
    assert "trot" in capsys.readouterr().out


def test_the_gait_keeping_term_adds_the_contact_schedule_penalties_to_the_tracking_reward():
    plain = make_training_env(FinetuneConfig(**TINY), history_length=2).env
    keeping = make_training_env(FinetuneConfig(**TINY, gait_keeping=-0.1), history_length=2).env
    for env in (plain, keeping):
        env.reset(seed=3)
    actions = np.zeros((2, 12), dtype=np.float32)
    _, reward_plain, *_, info_plain = plain.step(actions)
    _, reward_keeping, *_, info_keeping = keeping.step(actions)
    assert "reward_contact_schedule_force" not in info_plain
    penalty = info_keeping["reward_contact_schedule_force"] + info_keeping["reward_contact_schedule_vel"]
    assert np.all(penalty <= 0.0) and np.any(penalty < 0.0)
    np.testing.assert_allclose(reward_keeping, reward_plain + penalty, atol=1e-6)
    plain.close()
    keeping.close()


@pytest.mark.parametrize("field, value", [("gait_keeping", 0.1), ("speed_range", (0.5, 2.0))])
def test_finetune_config_refuses_a_bad_value_naming_it(field, value):
    with pytest.raises(ValueError, match=field):
        FinetuneConfig(**{field: value})


def test_randomization_scale_widens_every_training_range_about_its_middle():
    from dmloco_algos.dppo.finetune import training_randomization
    from dmloco_gym.randomization import DomainRandomization

    assert training_randomization(FinetuneConfig()) is None
    wide = training_randomization(FinetuneConfig(randomization_scale=1.5))
    assert wide.friction == pytest.approx((0.3125, 1.4375)) and wide.added_mass == pytest.approx((-2.0, 4.0))
    assert wide.action_delay == (0.0, 0.0)  # a fixed range stays fixed
    assert DomainRandomization(friction=(0.1, 0.5)).widened(3.0).friction == (0.0, pytest.approx(0.9))
    with pytest.raises(ValueError, match="randomization_scale=0"):
        FinetuneConfig(randomization_scale=0.0)
