"""One 50 Hz tick of an estimator that keeps each frame's encoding between ticks.

The frame encoder sees one frame at a time (no temporal mixing), so the encodings of the 14 older frames
in the history are the same as on the previous tick: re-encoding all 15 frames every tick wastes 14/15 of
the frame CNN. ``StreamingEstimator`` takes only the new frame plus the previous tick's encodings (a state,
like a recurrent policy's h/c) and returns the rays and the updated state. It gives the same rays as the
full network on the same 15-frame history.

Inputs (batch first): ``grid`` (B, 30, 180) this tick's range grid / 3; ``imu`` (B, 6) projected gravity
and angular velocity rad/s; ``frames_in`` (B, 180, 14, 32) the previous tick's ``frames_out``.
Outputs: ``rays`` (B, 180) as the full network's; ``frames_out`` (B, 180, 14, 32): the encodings of the
last 14 frames, azimuth first (the order the tokens read them in), oldest frame first along axis 2.

Episode start: the history is padded as in training (reasan.deploy.history.
SensorHistory: grids zero, IMU = the first reading). The padding frame's encoding is what the graph
returns as the newest entry of ``frames_out`` when fed a zero grid and the first IMU reading, so a runtime
runs the graph once that way, repeats that entry 14 times, and then runs the real tick. Keeping this out
of the graph saves a select over the whole state on every other tick.
"""

from __future__ import annotations

import torch
import torch.nn as nn

from reasan.estimator.model import FRAME_CHANNELS
from reasan.interface import ESTIMATOR_STATE_FRAME_AXIS, HISTORY_FRAMES, NUM_RAYS

STATE_SHAPE = (NUM_RAYS, HISTORY_FRAMES - 1, 2 * FRAME_CHANNELS)
"""Per-row shape of ``frames_in`` / ``frames_out``."""


class StreamingEstimator(nn.Module):
    """Wraps a trained estimator (any variant with ``frames`` and ``from_frames``; the main network's
    ``from_azimuth_major`` is used where present) for inference, in eval mode."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model
        self.eval()  # the wrapper too: an exporter restoring a training wrapper would put the network in training

    def forward(self, grid: torch.Tensor, imu: torch.Tensor,
                frames_in: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        new = self.model.frames(grid[:, None], imu[:, None])[:, 0]  # (B, 32, 180)
        history = torch.cat([frames_in, new.transpose(1, 2)[:, :, None]], dim=ESTIMATOR_STATE_FRAME_AXIS)  # (B, 180, 15, 32)
        if hasattr(self.model, "from_azimuth_major"):
            rays = self.model.from_azimuth_major(history)
        else:
            rays = self.model.from_frames(history.permute(0, 2, 3, 1))
        return rays, history[:, :, 1:]
