"""The exteroceptive estimator: a history of Mid-360 range grids + IMU -> 180 horizontal rays.

Inputs (batch first, oldest frame first):

* ``grid`` (B, 15, 30, 180): range grids of ``reasan.raycast.lidar_grid`` divided by 3 (1.0 = 3 m,
  empty cells 1.0); rows are elevation bands, columns azimuth bins (circular).
* ``imu`` (B, 15, 6): projected gravity (3, unit vector in the base frame) then body angular velocity
  (3, rad/s), one entry per 50 Hz step.

Output ``rays`` (B, 180): ranges along theta_k = -180 + 2k deg, normalised (1.0 = 3 m), no activation
and no clipping.

Variants (paper Table II): ``main`` (CNN + IMU MLP -> Transformer over azimuth tokens -> U-Net),
``gru`` (per-frame features -> MLP + GRU over time -> MLP), ``convgru`` (a convolutional GRU over time
instead of the Transformer, then the U-Net). ``agg`` is the main network trained with plain Huber loss.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import torch
import torch.nn as nn
import torch.nn.functional as F

from reasan.errors import ReasanError
from reasan.interface import GRID_ELEVATION_BINS, GRID_RANGE_M, HISTORY_FRAMES, IMU_DIM, NUM_RAYS

FRAME_CHANNELS = 16
"""Channels of each per-frame branch (LiDAR CNN and IMU MLP); the frame encoding has twice this."""


def check_inputs(grid: torch.Tensor, imu: torch.Tensor) -> None:
    """Raise ValueError naming the expected shapes unless grid is (B, 15, 30, 180) and imu (B, 15, 6)."""
    if grid.ndim != 4 or tuple(grid.shape[1:]) != (HISTORY_FRAMES, GRID_ELEVATION_BINS, NUM_RAYS):
        raise ValueError(f"grid must be (B, {HISTORY_FRAMES}, {GRID_ELEVATION_BINS}, {NUM_RAYS}) (frames oldest first, "
                         f"metres / {GRID_RANGE_M:g}), got {tuple(grid.shape)}")
    if imu.ndim != 3 or tuple(imu.shape[1:]) != (HISTORY_FRAMES, IMU_DIM) or imu.shape[0] != grid.shape[0]:
        raise ValueError(f"imu must be ({grid.shape[0]}, {HISTORY_FRAMES}, {IMU_DIM}) (projected gravity, angular "
                         f"velocity rad/s), got {tuple(imu.shape)}")


class FrameEncoder(nn.Module):
    """Shared per-frame features: (B, T, 30, 180) grid, (B, T, 6) imu -> (B, T, 32, 180).

    Channels 0-15: circular CNN over azimuth with the elevation rows as input channels; 16-31: the
    frame's IMU MLP output, identical at every azimuth."""

    def __init__(self, dropout: float = 0.1):
        super().__init__()
        self.lidar = nn.Sequential(
            nn.Conv1d(GRID_ELEVATION_BINS, 32, 3, padding=1, padding_mode="circular"), nn.ReLU(), nn.BatchNorm1d(32),
            nn.Dropout1d(dropout),
            nn.Conv1d(32, FRAME_CHANNELS, 3, padding=1, padding_mode="circular"), nn.ReLU(),
            nn.BatchNorm1d(FRAME_CHANNELS),
        )
        self.imu = nn.Sequential(nn.Linear(IMU_DIM, 32), nn.ReLU(), nn.Dropout(dropout),
                                 nn.Linear(32, FRAME_CHANNELS), nn.ReLU())

    def forward(self, grid: torch.Tensor, imu: torch.Tensor) -> torch.Tensor:
        b, t = grid.shape[:2]
        lidar = self.lidar(grid.reshape(b * t, GRID_ELEVATION_BINS, NUM_RAYS)).reshape(b, t, FRAME_CHANNELS, NUM_RAYS)
        motion = self.imu(imu).unsqueeze(-1).expand(b, t, FRAME_CHANNELS, NUM_RAYS)
        return torch.cat([lidar, motion], dim=2)


class DoubleConv(nn.Sequential):
    """(B, in, L) -> (B, out, L): twice [Conv1d k3 zero-padded, no bias -> BN -> ReLU -> Dropout1d]."""

    def __init__(self, in_ch: int, out_ch: int, mid_ch: int | None = None, dropout: float = 0.1):
        mid_ch = mid_ch or out_ch
        super().__init__(
            nn.Conv1d(in_ch, mid_ch, 3, padding=1, bias=False), nn.BatchNorm1d(mid_ch), nn.ReLU(), nn.Dropout1d(dropout),
            nn.Conv1d(mid_ch, out_ch, 3, padding=1, bias=False), nn.BatchNorm1d(out_ch), nn.ReLU(), nn.Dropout1d(dropout),
        )


class Up(nn.Module):
    """Linear x2 upsampling, zero-pad to the skip's length (odd lengths), concatenate the skip, DoubleConv."""

    def __init__(self, in_ch: int, out_ch: int, dropout: float):
        super().__init__()
        self.conv = DoubleConv(in_ch, out_ch, in_ch // 2, dropout)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        x = F.interpolate(x, scale_factor=2.0, mode="linear", align_corners=True)
        missing = skip.shape[-1] - x.shape[-1]
        x = F.pad(x, (missing // 2, missing - missing // 2))
        return self.conv(torch.cat([skip, x], dim=1))


class UNet1d(nn.Module):
    """(B, in, L) -> (B, L): three max-pool levels (L, L/2, L/4, L/8) of width, 2, 4 and 4 x ``width``
    channels, skips, 1x1 output conv (``out_ch`` values per position)."""

    def __init__(self, in_ch: int = 128, dropout: float = 0.1, width: int = 64, out_ch: int = 1):
        super().__init__()
        w = width
        self.inc = DoubleConv(in_ch, w, dropout=dropout)
        self.down = nn.ModuleList([DoubleConv(w, 2 * w, dropout=dropout), DoubleConv(2 * w, 4 * w, dropout=dropout),
                                   DoubleConv(4 * w, 4 * w, dropout=dropout)])
        self.up = nn.ModuleList([Up(8 * w, 2 * w, dropout), Up(4 * w, w, dropout), Up(2 * w, w, dropout)])
        self.out = nn.Conv1d(w, out_ch, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in, L) -> (B, out_ch, L) (out_ch 1: (B, L))."""
        skips = [self.inc(x)]
        for down in self.down:
            skips.append(down(F.max_pool1d(skips[-1], 2)))
        x = skips.pop()
        for up in self.up:
            x = up(x, skips.pop())
        x = self.out(x)
        return x.squeeze(1) if x.shape[1] == 1 else x


class RayEstimator(nn.Module):
    """The paper's estimator (~2.14 M parameters): frame features + learnable temporal encoding, one
    token per azimuth patch (15 x 32 x ``azimuth_patch`` -> ``d_model``) + learnable spatial encoding,
    Transformer encoder over the 180 / ``azimuth_patch`` tokens, U-Net head giving ``azimuth_patch`` rays
    per token. forward(grid, imu) -> rays, shapes as in the module docstring. The paper's network has one
    token per 2-degree azimuth bin (``azimuth_patch=1``)."""

    def __init__(self, d_model: int = 128, heads: int = 4, layers: int = 3, ff_dim: int = 512, dropout: float = 0.1,
                 unet_width: int = 64, attention_dropout: float | None = None, azimuth_patch: int = 1):
        """``attention_dropout`` (default: ``dropout``) drops attention weights in training only."""
        super().__init__()
        if NUM_RAYS % azimuth_patch:
            raise ReasanError(f"azimuth_patch={azimuth_patch} does not divide the {NUM_RAYS} rays")
        self.patch = azimuth_patch
        self.tokens = NUM_RAYS // azimuth_patch
        self.frames = FrameEncoder(dropout)
        self.temporal = nn.Parameter(torch.randn(HISTORY_FRAMES, 2 * FRAME_CHANNELS) * 0.02)
        self.token = nn.Linear(HISTORY_FRAMES * 2 * FRAME_CHANNELS * azimuth_patch, d_model)
        self.spatial = nn.Parameter(torch.randn(self.tokens, d_model) * 0.02)
        layer = nn.TransformerEncoderLayer(d_model, heads, ff_dim, dropout, activation="relu", batch_first=True,
                                           norm_first=False)
        # no nested-tensor fast path: every token is always present and ONNX export needs the plain ops
        self.transformer = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)
        if attention_dropout is not None:
            for encoder_layer in self.transformer.layers:
                encoder_layer.self_attn.dropout = attention_dropout
        self.head = UNet1d(d_model, dropout, unet_width, out_ch=azimuth_patch)

    def forward(self, grid: torch.Tensor, imu: torch.Tensor) -> torch.Tensor:
        check_inputs(grid, imu)
        return self.from_frames(self.frames(grid, imu))

    def from_frames(self, frames: torch.Tensor) -> torch.Tensor:
        """(B, 15, 32, 180) FrameEncoder features, oldest first -> rays (B, 180)."""
        return self.from_azimuth_major(frames.permute(0, 3, 1, 2))

    def from_azimuth_major(self, frames: torch.Tensor) -> torch.Tensor:
        """The same features azimuth first, (B, 180, 15, 32) -> rays (B, 180)."""
        b = frames.shape[0]
        x = frames + self.temporal
        # token j holds azimuth bins j*patch .. j*patch + patch - 1 of every frame
        tokens = self.token(x.reshape(b, self.tokens, -1)) + self.spatial  # (B, tokens, d)
        rays = self.head(self.transformer(tokens).transpose(1, 2))  # (B, tokens) or (B, patch, tokens)
        return rays if self.patch == 1 else rays.transpose(1, 2).reshape(b, NUM_RAYS)


class GRUEstimator(nn.Module):
    """Ablation REASAN-GRU: each frame's (32, 180) features flattened -> MLP -> GRU over the 15 frames;
    the last hidden state -> MLP -> 180 rays. No spatial structure is kept after the frame encoder."""

    def __init__(self, hidden: int = 256, dropout: float = 0.1):
        super().__init__()
        self.frames = FrameEncoder(dropout)
        self.embed = nn.Sequential(nn.Linear(2 * FRAME_CHANNELS * NUM_RAYS, hidden), nn.ReLU(), nn.Dropout(dropout))
        self.gru = nn.GRU(hidden, hidden, batch_first=True)
        self.out = nn.Sequential(nn.Linear(hidden, 512), nn.ReLU(), nn.Linear(512, NUM_RAYS))

    def forward(self, grid: torch.Tensor, imu: torch.Tensor) -> torch.Tensor:
        check_inputs(grid, imu)
        return self.from_frames(self.frames(grid, imu))

    def from_frames(self, frames: torch.Tensor) -> torch.Tensor:
        """(B, 15, 32, 180) FrameEncoder features, oldest first -> rays (B, 180)."""
        x = self.embed(frames.flatten(2))  # (B, 15, hidden)
        _, h = self.gru(x)
        return self.out(h[-1])


class ConvGRUCell(nn.Module):
    """GRU whose gates are circular Conv1d k3 over azimuth: x (B, in, 180), h (B, hidden, 180) -> h'."""

    def __init__(self, in_ch: int, hidden: int):
        super().__init__()
        self.gates = nn.Conv1d(in_ch + hidden, 2 * hidden, 3, padding=1, padding_mode="circular")
        self.candidate = nn.Conv1d(in_ch + hidden, hidden, 3, padding=1, padding_mode="circular")

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        update, reset = torch.sigmoid(self.gates(torch.cat([x, h], dim=1))).chunk(2, dim=1)
        candidate = torch.tanh(self.candidate(torch.cat([x, reset * h], dim=1)))
        return (1 - update) * h + update * candidate


class ConvGRUEstimator(nn.Module):
    """Ablation REASAN-ConvGRU: frame features -> convolutional GRU over the 15 frames (oldest first),
    keeping a (hidden, 180) map instead of a vector -> the main network's U-Net head."""

    def __init__(self, hidden: int = 128, dropout: float = 0.1):
        super().__init__()
        self.frames = FrameEncoder(dropout)
        self.cell = ConvGRUCell(2 * FRAME_CHANNELS, hidden)
        self.hidden = hidden
        self.head = UNet1d(hidden, dropout)

    def forward(self, grid: torch.Tensor, imu: torch.Tensor) -> torch.Tensor:
        check_inputs(grid, imu)
        return self.from_frames(self.frames(grid, imu))

    def from_frames(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 15, 32, 180) FrameEncoder features, oldest first -> rays (B, 180)."""
        h = x.new_zeros(x.shape[0], self.hidden, NUM_RAYS)
        for t in range(HISTORY_FRAMES):
            h = self.cell(x[:, t], h)
        return self.head(h)


ESTIMATORS: dict[str, Callable[[], nn.Module]] = {
    "main": RayEstimator, "gru": GRUEstimator, "convgru": ConvGRUEstimator, "agg": RayEstimator,
    "fast": functools.partial(RayEstimator, d_model=64, layers=2, ff_dim=128, unet_width=24, azimuth_patch=3,
                              attention_dropout=0.0),
    "lite": functools.partial(RayEstimator, d_model=64, layers=1, ff_dim=128, unet_width=16, azimuth_patch=3,
                              attention_dropout=0.0),
}
"""Variant name -> network. ``agg`` shares the main network and differs only in its training loss. ``fast`` is
the main network cut down for one CPU core of the robot: narrower (d_model 64, 2 layers, U-Net width 24) and
with one token per 6 degrees (``azimuth_patch=3``; each token outputs its 3 rays), so that attention and the
U-Net work on 60 positions instead of 180; docs/performance.md has its latency and accuracy. It trains without
attention-weight dropout: drawing that (B, heads, T, T) mask was 38 % of a CPU training step, and without it
attention runs as one fused kernel; inference is unchanged. ``lite`` is ``fast`` with one Transformer layer and
U-Net width 16 (0.23 M weights), for the 3 ms budget of the whole chain on one core."""


def build_estimator(variant: str) -> nn.Module:
    """A freshly initialised network of the named variant (main, gru, convgru, agg, fast, lite)."""
    if variant not in ESTIMATORS:
        raise ReasanError(f"unknown estimator variant {variant!r}; valid: {', '.join(ESTIMATORS)}")
    return ESTIMATORS[variant]()


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
