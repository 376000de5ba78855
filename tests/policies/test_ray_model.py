"""The ray actor-critic: the release's size, consistent batched/stepwise recurrence, ONNX parity."""

import onnxruntime as ort
import torch
from tensordict import TensorDict

from reasan.policies.export import export_onnx, rollout_parity
from reasan.policies.ray_model import CircularRayEncoder, RayRNNModel

GAUSSIAN = {"class_name": "rsl_rl.modules.distribution.GaussianDistribution", "init_std": 1.0}
CRITIC_RAYS = {"conv_channels": (8, 16, 32), "mlp_dims": (512, 512), "out_dim": 128}


def shield_obs(batch=4):
    return TensorDict({"proprio": torch.randn(batch, 12), "rays": torch.rand(batch, 180),
                       "priv": torch.randn(batch, 6), "critic_rays": torch.rand(batch, 540)}, batch_size=[batch])


def actor(obs):
    return RayRNNModel(obs, {"actor": ["proprio", "rays"]}, "actor", 3, hidden_dims=[512, 256, 128],
                       rnn_hidden_dim=256, distribution_cfg=GAUSSIAN)


def test_actor_and_critic_sizes_match_the_release():
    obs = shield_obs()
    a = actor(obs)
    # the release's shield actor has 782 675 weights in its ONNX export; + 3 action stds in training
    assert sum(p.numel() for p in a.parameters()) == 782_675 + 3
    critic = RayRNNModel(obs, {"critic": ["proprio", "priv", "critic_rays"]}, "critic", 1, hidden_dims=[512, 256, 128],
                         ray_groups=("critic_rays",), ray_encoder=CRITIC_RAYS)
    assert critic.rnn.rnn.input_size == 12 + 6 + 128
    assert critic(obs).shape == (4, 1)


def test_encoder_wraps_around():
    enc = CircularRayEncoder(1)
    rays = torch.rand(2, 180)
    shifted = torch.roll(rays, 12, dims=-1)  # 12 = product of the pool strides: the feature maps roll exactly
    fa = enc.conv(rays.view(2, 1, 180))
    fb = enc.conv(shifted.view(2, 1, 180))
    assert torch.allclose(torch.roll(fa, 1, dims=-1), fb, atol=1e-6)


def test_padded_trajectories_equal_stepwise_recurrence():
    torch.manual_seed(0)
    obs0 = shield_obs(3)
    model = actor(obs0)
    steps = [shield_obs(3) for _ in range(5)]
    model.reset()
    stepwise = torch.stack([model(o) for o in steps])  # (T, B, 3), hidden state carried
    seq = TensorDict({k: torch.stack([o[k] for o in steps]) for k in obs0.keys()}, batch_size=[5, 3])
    masks = torch.ones(5, 3, dtype=torch.bool)
    zeros = torch.zeros(1, 3, 256)
    batched = model(seq, masks=masks, hidden_state=(zeros, zeros.clone()))
    assert torch.allclose(batched, stepwise.reshape(batched.shape), atol=1e-5)


def test_onnx_export_matches_torch_over_50_steps(tmp_path):
    model = actor(shield_obs(1)).eval()
    path = tmp_path / "shield.onnx"
    export_onnx(model, path, {"family": "shield"})
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["proprio_obs", "ray_obs", "h_in", "c_in"]
    assert rollout_parity(model, path) <= 1e-5
