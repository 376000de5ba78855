"""TrajectoryRNNModel unpads by precomputed rows exactly as rsl-rl unpads by masks, and keeps RNNModel's weights."""

from __future__ import annotations

import pytest
import torch
from rsl_rl.models import RNNModel
from rsl_rl.utils import unpad_trajectories
from tensordict import TensorDict

from reasan.policies.recurrent import TrajectoryMasks, TrajectoryRNNModel, unpad
from host_reads import ScalarReads
from filled_storage import ENVS, STEPS, filled_storage


@pytest.mark.parametrize("mini_batches", [1, 3, ENVS])
def test_unpadding_by_rows_is_rsl_rls(mini_batches):
    for batch in filled_storage(2).recurrent_mini_batch_generator(mini_batches, num_epochs=1):
        assert isinstance(batch.masks, TrajectoryMasks)
        padded = batch.observations["rays"]  # (T, trajectories, 9)
        plain = batch.masks.as_subclass(torch.Tensor)
        expected = unpad_trajectories(padded, plain)
        assert expected.shape[:2] == (STEPS, batch.actions.shape[1])
        torch.testing.assert_close(unpad(padded, batch.masks), expected, rtol=0, atol=0)
        with ScalarReads() as mode:
            unpad(padded, batch.masks)
        assert not mode.counts


def test_gradients_flow_back_through_the_rows():
    batch = next(filled_storage(2).recurrent_mini_batch_generator(2, num_epochs=1))
    padded = batch.observations["rays"].clone().requires_grad_(True)
    unpad(padded, batch.masks).sum().backward()
    assert torch.equal(padded.grad, batch.masks.as_subclass(torch.Tensor)[..., None].expand_as(padded).float())


def test_the_model_has_rsl_rls_state_dict_and_random_stream():
    obs = TensorDict({"actor": torch.zeros(3, 4)}, batch_size=[3])
    groups = {"actor": ["actor"]}
    torch.manual_seed(1)
    ours = TrajectoryRNNModel(obs, groups, "actor", 2, hidden_dims=[8], rnn_hidden_dim=6)
    after_ours = torch.rand(3)
    torch.manual_seed(1)
    theirs = RNNModel(obs, groups, "actor", 2, hidden_dims=[8], rnn_hidden_dim=6)
    after_theirs = torch.rand(3)
    assert ours.state_dict().keys() == theirs.state_dict().keys()
    for key, value in theirs.state_dict().items():
        assert torch.equal(ours.state_dict()[key], value), key  # same seed, same initial weights
    assert torch.equal(after_ours, after_theirs)  # and the seed's stream goes on as after rsl-rl's model
