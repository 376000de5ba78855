"""Run an exported recurrent policy on ONNX Runtime with numpy (the robot-side runtime: no torch).

It keeps one LSTM state per batch row, resets rows on demand and checks its inputs. The loco policy takes
one input, ``act(obs)``; the ray policies (shield, nav) take two, ``act(proprio, rays)``. The simulator side
wraps it for torch tensors (reasan.policies.runners).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reasan.artifacts import onnx_session, session_metadata
from reasan.errors import ReasanError
from reasan.interface import STATE_INPUTS, STATE_OUTPUTS


def all_finite(x: np.ndarray) -> bool:
    """Whether every element is finite, in one reduction: a float64 sum of float32 values cannot overflow, and any
    NaN or inf (or +inf and -inf together) leaves it non-finite."""
    return bool(np.isfinite(x.sum(dtype=np.float64)))


class Policy:
    """Common interface: ``act(*inputs) -> actions (B, num_actions)``, ``reset(mask (B,))``.

    ``input_dims`` maps each input (``obs`` for loco; ``proprio_obs``, ``ray_obs`` for shield/nav) to
    its size; ``obs_dim`` is their sum."""

    obs_dim: int
    num_actions: int
    family: str
    metadata: dict
    input_dims: dict[str, int]
    batch: int

    @property
    def input_names(self) -> list[str]:
        return list(self.input_dims)

    def check_obs_dim(self, obs_dim: int, where: str) -> None:
        if obs_dim != self.obs_dim:
            raise ReasanError(f"policy expects {self.obs_dim} observations but {where} gives {obs_dim}; "
                              f"was it trained for another task?")

    def check_inputs(self, inputs: tuple, finite: bool = True) -> None:
        """One-line ReasanError for a wrong input count, size, batch or a non-finite value."""
        names = self.input_names
        if len(inputs) != len(names):
            raise ReasanError(f"{self.family} policy takes {len(names)} input(s) ({', '.join(names)}) "
                              f"but {len(inputs)} were given")
        for name, x in zip(names, inputs):
            shape = tuple(x.shape)
            if len(shape) != 2 or shape[1] != self.input_dims[name]:
                raise ReasanError(f"{self.family} policy input {name!r} expects {self.input_dims[name]} values per row "
                                  f"(shape (batch, {self.input_dims[name]})) but was given shape {shape}")
            if shape[0] != self.batch:
                raise ReasanError(f"{self.family} policy holds LSTM states for {self.batch} row(s) but input {name!r} "
                                  f"has {shape[0]}; build it with batch={shape[0]}")
            if finite and not self._finite(x):
                raise ReasanError(f"non-finite observation in input {name!r} of the {self.family} policy; "
                                  f"check the sensor inputs")

    def _finite(self, x) -> bool:
        if hasattr(x, "isfinite"):  # a tensor of the simulator side (duck-typed: no torch import here)
            return bool(x.isfinite().all())
        return all_finite(np.asarray(x))


class OnnxPolicy(Policy):
    """An exported policy on ONNX Runtime (CPU); input names and sizes are read from the session."""

    def __init__(self, path: Path, batch: int = 1, num_threads: int = 1):
        if not Path(path).is_file():
            raise ReasanError(f"ONNX model {str(path)!r} not found; export one with reasan-export RUN --out DIR")
        self.path = Path(path)
        self.session = onnx_session(path, num_threads)
        self.metadata = session_metadata(self.session)
        if not self.metadata:
            raise ReasanError(f"{str(path)!r} has no reasan metadata; export it with reasan-export")
        if "family" not in self.metadata:
            raise ReasanError(f"{str(path)!r}: its metadata lacks 'family' (loco, shield or nav); re-export it with "
                              f"reasan-export")
        self.family = self.metadata["family"]
        self.batch = batch
        inputs = {i.name: i.shape for i in self.session.get_inputs()}
        if not set(STATE_INPUTS) <= set(inputs):
            raise ReasanError(f"{str(path)!r} has inputs {list(inputs)}; a recurrent policy needs h_in and c_in")
        self.input_dims = {name: int(shape[-1]) for name, shape in inputs.items() if name not in STATE_INPUTS}
        self.obs_dim = sum(self.input_dims.values())
        if self.metadata.get("obs_dim", self.obs_dim) != self.obs_dim:
            raise ReasanError(f"{str(path)!r}: metadata says {self.metadata['obs_dim']} observations but the graph "
                              f"takes {self.obs_dim}; re-export it")
        self.num_actions = int(self.metadata.get("num_actions", self.session.get_outputs()[0].shape[-1]))
        outputs = [o.name for o in self.session.get_outputs()]
        if len(outputs) != 3 or not set(STATE_OUTPUTS) <= set(outputs):
            raise ReasanError(f"{str(path)!r} has outputs {outputs}; a recurrent policy returns actions, h_out and c_out")
        self._outputs = [next(o for o in outputs if o not in STATE_OUTPUTS), *STATE_OUTPUTS]
        layers, _, hidden = inputs["h_in"]  # (num_layers, batch, hidden)
        self.h = np.zeros((layers, batch, hidden), np.float32)
        self.c = np.zeros_like(self.h)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Zero the LSTM state of the rows in ``mask`` (bool (B,) or indices), or of all rows."""
        if mask is None:
            self.h[:] = 0.0
            self.c[:] = 0.0
        else:
            rows = np.asarray(mask)
            self.h[:, rows] = 0.0
            self.c[:, rows] = 0.0

    def act(self, *inputs: np.ndarray, check: bool = True) -> np.ndarray:
        """float32 arrays (B, size), one per input -> actions (B, num_actions). ``check=False`` skips the
        conversion and the shape and finiteness checks, for callers that built the inputs from checked data."""
        if check:
            inputs = tuple(np.asarray(x, np.float32) for x in inputs)
            self.check_inputs(inputs)
        feeds = dict(zip(self.input_dims, inputs))
        feeds[STATE_INPUTS[0]], feeds[STATE_INPUTS[1]] = self.h, self.c
        actions, self.h, self.c = self.session.run(self._outputs, feeds)
        return actions
