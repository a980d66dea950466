"""Shared test setup: offscreen rendering, one torch thread, registered envs."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

import pytest  # noqa: E402

import dmloco_gym  # noqa: E402,F401

try:
    import torch  # noqa: E402

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover
    pass

ENV_IDS = sorted(dmloco_gym.ENV_IDS)


@pytest.fixture(params=ENV_IDS)
def env_id(request):
    return request.param
