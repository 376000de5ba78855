"""One 50 Hz tick of an estimator that keeps each frame's encoding between ticks.

The frame encoder sees one frame at a time (no temporal mixing), so the encodings of the 14 older frames
in the history are the same as on the previous tick: re-encoding all 15 frames every tick wastes 14/15 of
the frame CNN. ``StreamingEstimator`` takes only the new frame plus the previous tick's encodings (a state,
like a recurrent policy's h/c) and returns the rays and the updated state. It gives the same rays as the
full network on the same 15-frame history, including the episode start, where the history is padded as
in training (reasan.deploy.history.SensorHistory: grids zero, IMU = the first reading).

Inputs (batch first): ``grid`` (B, 30, 180) this tick's range grid / 3; ``imu`` (B, 6) projected gravity
and angular velocity rad/s; ``frames_in`` (B, 14, 32, 180) the previous tick's ``frames_out``; ``first``
(B,) 1.0 on an episode's first tick (``frames_in`` is then ignored), else 0.0.
Outputs: ``rays`` (B, 180) as the full network's; ``frames_out`` (B, 14, 32, 180).
"""

from __future__ import annotations

import torch
import torch.nn as nn

from reasan.estimator.model import FRAME_CHANNELS
from reasan.interface import GRID_ELEVATION_BINS, HISTORY_FRAMES, NUM_RAYS

STATE_SHAPE = (HISTORY_FRAMES - 1, 2 * FRAME_CHANNELS, NUM_RAYS)
"""Per-row shape of ``frames_in`` / ``frames_out``."""


class StreamingEstimator(nn.Module):
    """Wraps a trained estimator (any variant with ``frames`` and ``from_frames``) for inference; the
    wrapped network is put in eval mode, whose BatchNorm statistics fix the encoding of an empty grid."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model
        self.eval()  # the wrapper too: an exporter restoring a training wrapper would put the network in training
        with torch.no_grad():  # grids before the episode's first frame are all zero
            empty = model.frames.lidar(torch.zeros(1, GRID_ELEVATION_BINS, NUM_RAYS))
        self.register_buffer("empty_lidar", empty)  # (1, 16, 180)

    def forward(self, grid: torch.Tensor, imu: torch.Tensor, frames_in: torch.Tensor,
                first: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b = grid.shape[0]
        new = self.model.frames(grid[:, None], imu[:, None])[:, 0]  # (B, 32, 180)
        padding = torch.cat([self.empty_lidar.expand(b, -1, -1), new[:, FRAME_CHANNELS:]], dim=1)
        padding = padding[:, None].expand(b, HISTORY_FRAMES - 1, -1, -1)
        older = torch.where(first.reshape(b, 1, 1, 1) > 0.5, padding, frames_in)
        history = torch.cat([older, new[:, None]], dim=1)  # (B, 15, 32, 180), oldest first
        return self.model.from_frames(history), history[:, 1:]
