"""Pretraining's EMA and LR schedule are diffusers', and a run matches the hand-written versions they replaced."""

import copy
import math

import pytest
import torch
from diffusers.training_utils import EMAModel
from diffusion_helpers import tiny_pretrain_config

import dmloco_algos.diffusion.pretrain as pretrain_module
from dmloco_algos.diffusion.pretrain import EMA, cosine_with_warmup, pretrain, read_summary


class HandWrittenEMA:
    """The EMA pretraining used before diffusers' (the oracle): decay min(max, 1 - (1 + n)^-power)."""

    def __init__(self, network, power=0.75, max_decay=0.9999):
        self.network = copy.deepcopy(network).requires_grad_(False).eval()
        self.power, self.max_decay, self.updates = power, max_decay, 0

    @torch.no_grad()
    def update(self, network):
        decay = min(self.max_decay, 1.0 - (1.0 + self.updates) ** -self.power)
        for average, current in zip(self.network.parameters(), network.parameters()):
            average.mul_(decay).add_(current.detach(), alpha=1.0 - decay)
        self.updates += 1

    def state_dict(self):
        return {"weights": self.network.state_dict(), "updates": self.updates}


def hand_written_cosine(optimizer, warmup_steps, total_steps):
    def factor(step):
        if step < warmup_steps:
            return step / max(1, warmup_steps)
        progress = (step - warmup_steps) / max(1, total_steps - warmup_steps)
        return 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))

    return torch.optim.lr_scheduler.LambdaLR(optimizer, factor)


def test_ema_is_diffusers_and_follows_the_warm_up_decay():
    torch.manual_seed(0)
    network = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.Linear(4, 2))
    ema, oracle = EMA(network, power=0.75, max_decay=0.99), HandWrittenEMA(network, power=0.75, max_decay=0.99)
    assert isinstance(ema.average, EMAModel)
    for _ in range(600):  # far enough for the decay to reach max_decay
        with torch.no_grad():
            for param in network.parameters():
                param.add_(torch.randn_like(param) * 0.1)
        ema.update(network)
        oracle.update(network)
    assert ema.updates == oracle.updates == 600 and ema.decay() == 0.99
    for mine, theirs in zip(ema.network.parameters(), oracle.network.parameters()):
        torch.testing.assert_close(mine, theirs, rtol=1e-5, atol=1e-6)


def test_ema_state_round_trips():
    network = torch.nn.Linear(3, 2)
    ema = EMA(network)
    for _ in range(3):
        ema.update(network)
    again = EMA(torch.nn.Linear(3, 2))
    again.load_state_dict(ema.state_dict())
    assert again.updates == 3 and again.decay() == ema.decay()
    assert all(torch.equal(a, b) for a, b in zip(again.average.shadow_params, ema.average.shadow_params))


@pytest.mark.parametrize(("warmup", "total"), [(0, 10), (3, 10), (10, 10), (500, 20_000)])
def test_cosine_warm_up_equals_the_hand_written_schedule_exactly(warmup, total):
    def factors(make):
        optimizer = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
        schedule = make(optimizer, warmup, total)
        out = []
        for _ in range(min(total, 2000) + 1):
            out.append(schedule.get_last_lr()[0])
            optimizer.step()
            schedule.step()
        return out

    assert factors(cosine_with_warmup) == factors(hand_written_cosine)


def test_a_tiny_run_is_unchanged_by_the_library_versions(tmp_path, monkeypatch):
    """Raw weights, LR and train losses bit-identical; EMA weights and val losses within float rounding."""
    config = tiny_pretrain_config()
    pretrain(config, tmp_path / "library", progress=False)
    monkeypatch.setattr(pretrain_module, "EMA", HandWrittenEMA)
    monkeypatch.setattr(pretrain_module, "cosine_with_warmup", hand_written_cosine)
    pretrain(config, tmp_path / "hand", progress=False)

    library = torch.load(tmp_path / "library" / "checkpoint.pt", weights_only=True)
    hand = torch.load(tmp_path / "hand" / "checkpoint.pt", weights_only=True)
    assert all(torch.equal(library["model"][key], hand["model"][key]) for key in hand["model"])
    assert library["lr_scheduler"] == hand["lr_scheduler"] and library["ema"]["updates"] == hand["ema"]["updates"]
    for key, value in hand["ema"]["weights"].items():
        torch.testing.assert_close(library["ema"]["weights"][key], value, rtol=1e-5, atol=1e-6)
    ours, theirs = read_summary(tmp_path / "library")["history"], read_summary(tmp_path / "hand")["history"]
    assert [point[:2] for point in ours] == [point[:2] for point in theirs]
    for (_, _, val_ours), (_, _, val_theirs) in zip(ours, theirs):
        assert (val_ours is None and val_theirs is None) or val_ours == pytest.approx(val_theirs, rel=1e-5)
