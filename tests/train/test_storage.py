"""TrajectoryStorage yields rsl-rl's recurrent mini-batches without re-deriving their layout per mini-batch."""

from __future__ import annotations

import pytest
import torch
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from reasan.train.storage import TrajectoryStorage
from filled_storage import ENVS, filled_storage
from host_reads import ScalarReads

def assert_same(a, b) -> None:
    if isinstance(a, (tuple, list)):
        assert type(a) is type(b) and len(a) == len(b)
        for x, y in zip(a, b):
            assert_same(x, y)
    elif isinstance(a, TensorDict):
        assert a.batch_size == b.batch_size and set(a.keys()) == set(b.keys())
        for key in a.keys():
            assert torch.equal(a[key], b[key])
    else:
        assert torch.equal(a, b)


@pytest.mark.parametrize("hidden_states", [2, 1], ids=["lstm", "gru"])
@pytest.mark.parametrize("mini_batches", [1, 3, ENVS])
def test_the_batches_are_rsl_rls(hidden_states, mini_batches):
    s = filled_storage(hidden_states)
    ours = list(s.recurrent_mini_batch_generator(mini_batches, num_epochs=2))
    theirs = list(RolloutStorage.recurrent_mini_batch_generator(s, mini_batches, num_epochs=2))
    assert len(ours) == len(theirs) == 2 * mini_batches
    fields = ("observations", "actions", "values", "advantages", "returns", "old_actions_log_prob",
              "old_distribution_params", "hidden_states", "masks")
    for a, b in zip(ours, theirs):
        for name in fields:
            assert_same(getattr(a, name), getattr(b, name))


def reads(generator) -> int:
    with ScalarReads() as mode:
        for _ in generator:
            pass
    return sum(mode.counts.values())


def test_the_host_reads_do_not_grow_with_epochs_or_mini_batches():
    s = filled_storage(2)
    few, many = reads(s.recurrent_mini_batch_generator(2, 1)), reads(s.recurrent_mini_batch_generator(ENVS, 5))
    assert few == many
    assert reads(RolloutStorage.recurrent_mini_batch_generator(s, ENVS, 5)) > 10 * many


def test_a_bad_mini_batch_count_is_refused():
    with pytest.raises(ValueError, match="num_mini_batches"):
        next(filled_storage(2).recurrent_mini_batch_generator(ENVS + 1))


def one_iteration(tmp_path, make_loco_cfg, sync_free: bool):
    from reasan.tasks.registry import get_task
    from reasan.train.runner import Trainer

    task = get_task("loco")
    env_cfg, agent_cfg = make_loco_cfg(4, clean=False), task.agent_cfg()
    agent_cfg.sync_free_batches = sync_free
    agent_cfg.ppo.num_mini_batches = 2
    torch.manual_seed(0)
    trainer = Trainer(task, env_cfg, agent_cfg, task.make_env(env_cfg), tmp_path / str(sync_free), device="cpu")
    trainer.train(1, verbose=False)
    return trainer


def test_ppo_learns_the_same_over_either_storage(tmp_path, make_loco_cfg):
    ours, theirs = (one_iteration(tmp_path, make_loco_cfg, flag) for flag in (True, False))
    assert type(ours.alg.storage) is TrajectoryStorage and type(theirs.alg.storage) is RolloutStorage
    for key, value in theirs.alg.save()["actor_state_dict"].items():
        torch.testing.assert_close(ours.alg.save()["actor_state_dict"][key], value)
