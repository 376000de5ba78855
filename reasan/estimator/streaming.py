"""One 50 Hz tick of an estimator that keeps each frame's encoding between ticks.

The frame encoder sees one frame at a time (no temporal mixing), so the encodings of the 14 older frames
in the history are the same as on the previous tick: re-encoding all 15 frames every tick wastes 14/15 of
the frame CNN. ``StreamingEstimator`` takes only the new frame plus the previous tick's encodings (a state,
like a recurrent policy's h/c) and returns the rays and the updated state. It gives the same rays as the
full network on the same 15-frame history.

The state is two tensors, because half of a frame's encoding (the IMU MLP's output) is the same at every
azimuth: ``lidar`` (B, 180, 14, 16), the LiDAR CNN's channels, azimuth first (the order the tokens read
them in), and ``motion`` (B, 14, 16), the IMU MLP's; both hold the 14 older frames oldest first along their
second-to-last axis (reasan.interface.ESTIMATOR_STATE_FRAME_AXIS). Inputs (batch first): ``grid`` (B, 30,
180) this tick's range grid / 3; ``imu`` (B, 6) projected gravity and angular velocity rad/s;
``lidar_in``, ``motion_in`` the previous tick's ``lidar_out``, ``motion_out``. Outputs: ``rays`` (B, 180)
as the full network's, ``lidar_out``, ``motion_out``.

For the main network (RayEstimator) the tick is rewritten for inference with the same weights, exactly
(up to float rounding): the token projection is split into its LiDAR columns and the IMU columns summed
over the azimuth patch (so the IMU part is one small product instead of one per token), the learnable
temporal encoding folds into the projection's bias, the Transformer layers run as plain 2-D matrix
products without the exporter's per-head reshapes, and the U-Net's upsampling is one matrix product per
level. Together these take a quarter off the tick on one CPU core. Other variants get their full frame
encodings back from the two states.

Episode start: the history is padded as in training (reasan.deploy.history.SensorHistory: grids zero, IMU =
the first reading). The padding frame's encodings are what the graph returns as the newest entries of its
state outputs when fed a zero grid and the first IMU reading, so a runtime runs the graph once that way,
repeats those entries 14 times, and then runs the real tick. Keeping this out of the graph saves a select
over the whole state on every other tick.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from reasan.errors import ReasanError
from reasan.estimator.model import FRAME_CHANNELS, RayEstimator
from reasan.interface import ESTIMATOR_STATE_FRAME_AXIS, HISTORY_FRAMES, NUM_RAYS

STATE_SHAPES = ((NUM_RAYS, HISTORY_FRAMES - 1, FRAME_CHANNELS), (HISTORY_FRAMES - 1, FRAME_CHANNELS))
"""Per-row shapes of the two states (lidar, motion), in the order of reasan.interface.ESTIMATOR_STEP_INPUTS."""


def encoder_layer(layer: nn.TransformerEncoderLayer, x: torch.Tensor, batch: int) -> torch.Tensor:
    """``layer`` (post-norm, ReLU, eval) on tokens flattened to (batch * L, d) -> the same shape."""
    if layer.norm_first or layer.activation_relu_or_gelu != 1:
        raise ReasanError("the streaming estimator rewrites post-norm ReLU Transformer layers only")
    attn = layer.self_attn
    d, heads = attn.embed_dim, attn.num_heads
    length = x.shape[0] // batch
    qkv = F.linear(x, attn.in_proj_weight, attn.in_proj_bias).reshape(batch, length, 3, heads, d // heads)
    q, k, v = qkv.permute(2, 0, 3, 1, 4)  # each (batch, heads, L, d / heads)
    weights = torch.softmax(torch.matmul(q * (d // heads) ** -0.5, k.transpose(-1, -2)), dim=-1)
    mixed = torch.matmul(weights, v).permute(0, 2, 1, 3).reshape(batch * length, d)
    x = layer.norm1(x + attn.out_proj(mixed))
    return layer.norm2(x + layer.linear2(F.relu(layer.linear1(x))))


class _TokenProjection(nn.Module):
    """RayEstimator's temporal encoding + token projection, for frames split into LiDAR channels (B, 180, 15, C)
    and IMU channels (B, 15, C): the IMU channels are the same at every azimuth, so their columns of the
    projection are summed over the patch and applied once per row, and the temporal encoding becomes bias."""

    def __init__(self, model: RayEstimator):
        super().__init__()
        weight = model.token.weight.detach()  # (d, patch * 15 * 2C), input order (patch, frame, channel)
        d = weight.shape[0]
        per_bin = weight.reshape(d, model.patch, HISTORY_FRAMES, 2 * FRAME_CHANNELS)
        self.lidar = nn.Linear(model.patch * HISTORY_FRAMES * FRAME_CHANNELS, d)
        self.motion = nn.Linear(HISTORY_FRAMES * FRAME_CHANNELS, d, bias=False)
        temporal = (per_bin * model.temporal.detach()).sum(dim=(1, 2, 3))
        with torch.no_grad():
            self.lidar.weight.copy_(per_bin[..., :FRAME_CHANNELS].reshape(d, -1))
            self.lidar.bias.copy_(model.token.bias.detach() + temporal)
            self.motion.weight.copy_(per_bin[..., FRAME_CHANNELS:].sum(dim=1).reshape(d, -1))
        self.tokens = model.tokens
        self.register_buffer("spatial", model.spatial.detach().clone())

    def forward(self, lidar: torch.Tensor, motion: torch.Tensor) -> torch.Tensor:
        """(B, 180, 15, C), (B, 15, C) -> tokens (B * tokens, d), row-major over (batch, token)."""
        b = lidar.shape[0]
        tokens = self.lidar(lidar.reshape(b, self.tokens, -1)) + self.motion(motion.reshape(b, 1, -1))
        return (tokens + self.spatial).reshape(b * self.tokens, -1)


def upsample_matrix(length_in: int, length_out: int) -> torch.Tensor:
    """(length_in, length_out) M such that x @ M is UNet1d's Up resampling of x (..., length_in): linear x2 with
    aligned corners, zero-padded to the skip's length. One product instead of a Resize and a Pad node."""
    up = F.interpolate(torch.eye(length_in)[None], scale_factor=2.0, mode="linear", align_corners=True)[0]
    missing = length_out - up.shape[-1]
    return F.pad(up, (missing // 2, missing - missing // 2))


class _Head(nn.Module):
    """RayEstimator's U-Net head with each Up's resampling as one matrix product (upsample_matrix)."""

    def __init__(self, head: nn.Module, length: int):
        super().__init__()
        self.head = head
        lengths = [length]
        for _ in head.down:
            lengths.append(lengths[-1] // 2)  # max_pool1d(2) floors
        for i, (short, long) in enumerate(zip(lengths[:0:-1], lengths[-2::-1])):
            self.register_buffer(f"up{i}", upsample_matrix(short, long))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, d, L) -> (B, out_ch, L) (out_ch 1: (B, L)), as UNet1d.forward."""
        skips = [self.head.inc(x)]
        for down in self.head.down:
            skips.append(down(F.max_pool1d(skips[-1], 2)))
        x = skips.pop()
        for i, up in enumerate(self.head.up):
            x = up.conv(torch.cat([skips.pop(), torch.matmul(x, getattr(self, f"up{i}"))], dim=1))
        x = self.head.out(x)
        return x.squeeze(1) if x.shape[1] == 1 else x


class StreamingEstimator(nn.Module):
    """Wraps a trained estimator (any variant with ``frames`` and ``from_frames``) for inference, in eval mode."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model
        main = isinstance(model, RayEstimator)
        self.project = _TokenProjection(model) if main else None
        self.head = _Head(model.head, model.tokens) if main else None
        self.eval()  # the wrapper too: an exporter restoring a training wrapper would put the network in training

    def forward(self, grid: torch.Tensor, imu: torch.Tensor, lidar_in: torch.Tensor,
                motion_in: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        frames = self.model.frames
        axis = ESTIMATOR_STATE_FRAME_AXIS
        lidar = torch.cat([lidar_in, frames.lidar(grid).transpose(1, 2).unsqueeze(axis)], dim=axis)  # (B, 180, 15, C)
        motion = torch.cat([motion_in, frames.imu(imu).unsqueeze(axis)], dim=axis)  # (B, 15, C)
        rays = self._rays(lidar, motion) if self.project is not None else self.model.from_frames(
            torch.cat([lidar.permute(0, 2, 3, 1), motion.unsqueeze(-1).expand(-1, -1, -1, NUM_RAYS)], dim=2))
        return rays, lidar.narrow(axis, 1, HISTORY_FRAMES - 1), motion.narrow(axis, 1, HISTORY_FRAMES - 1)

    def _rays(self, lidar: torch.Tensor, motion: torch.Tensor) -> torch.Tensor:
        """RayEstimator.from_azimuth_major on the split frames, rewritten for inference."""
        b, model = lidar.shape[0], self.model
        x = self.project(lidar, motion)
        for layer in model.transformer.layers:
            x = encoder_layer(layer, x, b)
        if model.transformer.norm is not None:
            x = model.transformer.norm(x)
        rays = self.head(x.reshape(b, model.tokens, -1).transpose(1, 2))  # (B, tokens) or (B, patch, tokens)
        return rays if model.patch == 1 else rays.transpose(1, 2).reshape(b, NUM_RAYS)
