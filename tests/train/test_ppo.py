"""SyncFreePPO learns what rsl-rl's PPO learns, adaptive learning rate included, without host reads per mini-batch."""

from __future__ import annotations

import pytest
import torch
from rsl_rl.algorithms import PPO
from tensordict import TensorDict

from reasan.errors import ReasanError
from reasan.policies.recurrent import TrajectoryRNNModel
from reasan.train.ppo import SyncFreePPO
from reasan.train.storage import TrajectoryStorage
from host_reads import ScalarReads

ENVS, STEPS, ACTIONS = 6, 8, 2
GROUPS = {"actor": ["actor"], "critic": ["critic"]}


DEVICES = ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA"))]


def make(alg_cls, fused: bool, desired_kl: float, device: str = "cpu"):
    torch.manual_seed(0)
    obs = TensorDict({"actor": torch.zeros(ENVS, 4), "critic": torch.zeros(ENVS, 5)}, batch_size=[ENVS])
    model = dict(hidden_dims=[16], rnn_hidden_dim=8)
    actor = TrajectoryRNNModel(obs, GROUPS, "actor", ACTIONS, distribution_cfg={
        "class_name": "reasan.policies.distribution:SyncFreeGaussian", "init_std": 1.0, "std_type": "scalar"}, **model)
    critic = TrajectoryRNNModel(obs, GROUPS, "critic", 1, **model)
    alg = alg_cls(actor, critic, TrajectoryStorage("rl", ENVS, STEPS, obs.to(device), [ACTIONS], device=device),
                  num_learning_epochs=2, num_mini_batches=3, learning_rate=1e-3, desired_kl=desired_kl, device=device)
    if fused:
        alg.optimizer = torch.optim.Adam(alg.optimizer.param_groups[0]["params"], lr=1e-3, fused=True)
    return alg


@torch.inference_mode()
def rollout(alg, seed: int) -> None:
    """One rollout of random observations, rewards and episode ends, the same for every algorithm given ``seed``."""
    g = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)  # the actions' noise
    for _ in range(STEPS):
        obs = TensorDict({"actor": torch.randn(ENVS, 4, generator=g), "critic": torch.randn(ENVS, 5, generator=g)},
                         batch_size=[ENVS]).to(alg.device)
        alg.act(obs)
        dones = (torch.rand(ENVS, generator=g) < 0.25).float().to(alg.device)
        alg.process_env_step(obs, torch.randn(ENVS, generator=g).to(alg.device), dones, {"time_outs": dones * 0})
    alg.compute_returns(TensorDict({"actor": torch.randn(ENVS, 4, generator=g),
                                    "critic": torch.randn(ENVS, 5, generator=g)}, batch_size=[ENVS]).to(alg.device))


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("fused", [False, True], ids=["adam", "fused-adam"])
@pytest.mark.parametrize("desired_kl", [1e-6, 1.0], ids=["kl-high", "kl-low"])
def test_the_update_is_rsl_rls(fused, desired_kl, device):
    ours, theirs = make(SyncFreePPO, fused, desired_kl, device), make(PPO, fused, desired_kl, device)
    for seed in range(3):
        rollout(ours, seed)
        rollout(theirs, seed)
        (our_losses, our_stats), (their_losses, their_stats) = ours.update(), theirs.update()
        assert our_losses.keys() == their_losses.keys()
        for key, value in their_losses.items():
            assert our_losses[key] == pytest.approx(value, rel=1e-4, abs=1e-6)
        assert our_stats["Optimizer/learning_rate"] == pytest.approx(their_stats["Optimizer/learning_rate"], rel=1e-5)
    # the schedule moved the rate (down for a tiny target KL, up for a large one) and both agree
    assert ours.learning_rate != pytest.approx(1e-3)
    assert isinstance(ours.optimizer.param_groups[0]["lr"], float)
    for (name, a), b in zip(ours.actor.state_dict().items(), theirs.actor.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5, msg=name)


def test_the_update_reads_the_device_a_fixed_number_of_times():
    """Host reads per update do not grow with mini-batches or epochs (rsl-rl's grow: five per mini-batch)."""
    def reads(alg_cls, epochs: int, mini_batches: int) -> int:
        alg = make(alg_cls, fused=True, desired_kl=0.01)
        alg.num_learning_epochs, alg.num_mini_batches = epochs, mini_batches
        rollout(alg, 0)
        with ScalarReads() as mode:
            alg.update()
        return sum(mode.counts.values())

    few, many = reads(SyncFreePPO, 1, 1), reads(SyncFreePPO, 3, ENVS)
    assert few == many
    assert reads(PPO, 3, ENVS) > many + 5 * 3 * ENVS


def test_rnd_or_symmetry_is_refused():
    with pytest.raises(ReasanError, match="RND or symmetry"):
        SyncFreePPO(None, None, None, symmetry_cfg={"use_data_augmentation": True})
