"""examples/average_policies.py: the averaged checkpoint's weights are the element-wise mean, and it loads."""

import pytest
import torch
from diffusion_helpers import tiny_policy
from example_helpers import load_example

from dmloco_algos.diffusion.policy import DiffusionPolicy


@pytest.fixture(scope="module")
def soup():
    return load_example("average_policies")


def test_the_average_of_two_checkpoints_is_their_element_wise_mean_and_loads(soup, tmp_path):
    paths = [tiny_policy(seed=seed).save_checkpoint(tmp_path / f"{seed}.pt") for seed in (0, 1)]
    assert soup.main([*map(str, paths), "--out", str(tmp_path / "soup.pt")]) == 0
    a, b = (DiffusionPolicy.load_checkpoint(path).network.state_dict() for path in paths)
    averaged = DiffusionPolicy.load_checkpoint(tmp_path / "soup.pt").network.state_dict()
    assert any(not torch.equal(a[key], b[key]) for key in a)
    for key in a:
        torch.testing.assert_close(averaged[key], (a[key] + b[key]) / 2)


def test_checkpoints_of_another_layout_are_refused_by_name(soup, tmp_path):
    first = tiny_policy(history_length=4).save_checkpoint(tmp_path / "h4.pt")
    other = tiny_policy(history_length=6).save_checkpoint(tmp_path / "h6.pt")
    with pytest.raises(ValueError, match="h6.pt"):
        soup.average_policies([first, other])
    with pytest.raises(ValueError, match="at least two"):
        soup.average_policies([first])
