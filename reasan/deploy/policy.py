"""Run a trained recurrent policy from a checkpoint (torch) or an exported ONNX file (ONNX Runtime).

Both keep one LSTM state per batch row and reset rows on demand; both check the observation size.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch
from rsl_rl.models import RNNModel
from tensordict import TensorDict

from reasan.deploy.metadata import METADATA_KEY
from reasan.errors import ReasanError
from reasan.policies.agent import AgentCfg
from reasan import config


def build_actor(infos: dict, state_dict: dict) -> RNNModel:
    """The rsl-rl actor of a reasan checkpoint, weights loaded, in eval mode on CPU."""
    agent = config.from_dict(AgentCfg, infos["agent_cfg"]).to_rsl_rl()
    obs = TensorDict({"actor": torch.zeros(1, infos["obs_dims"]["actor"])}, batch_size=[1])
    kwargs = {k: v for k, v in agent["actor"].items() if k != "class_name"}
    actor = RNNModel(obs, {"actor": ["actor"]}, "actor", infos["num_actions"], **kwargs)
    try:
        actor.load_state_dict(state_dict)
    except RuntimeError as err:
        raise ReasanError(f"checkpoint weights do not match its own config ({str(err).splitlines()[0]})") from None
    return actor.eval()


class Policy:
    """Common interface: ``act(obs (B, obs_dim)) -> actions (B, num_actions)``, ``reset(mask (B,))``."""

    obs_dim: int
    num_actions: int
    family: str
    metadata: dict

    def check_obs_dim(self, obs_dim: int, where: str) -> None:
        if obs_dim != self.obs_dim:
            raise ReasanError(f"policy expects {self.obs_dim} observations but {where} gives {obs_dim}; "
                              f"was it trained for another task?")


class TorchPolicy(Policy):
    """A checkpoint's actor on ``device`` with one LSTM state per batch row (also the frozen lower module
    inside an env: reset the rows of the worlds that reset)."""

    def __init__(self, path: Path, batch: int = 1, device: str | torch.device = "cpu"):
        from reasan.train.checkpoint import latest_checkpoint, load_checkpoint

        path = latest_checkpoint(path)
        ckpt = load_checkpoint(path)
        infos = ckpt["infos"]
        self.metadata = infos
        self.family = infos["family"]
        self.obs_dim = infos["obs_dims"]["actor"]
        self.num_actions = infos["num_actions"]
        self.device = torch.device(device)
        self.actor = build_actor(infos, ckpt["actor_state_dict"]).as_onnx().eval().to(self.device)
        self.h = torch.zeros(self.actor.num_layers, batch, self.actor.hidden_size, device=self.device)
        self.c = torch.zeros_like(self.h)

    @torch.inference_mode()  # the states were made in inference mode by act()
    def reset(self, mask: torch.Tensor | None = None) -> None:
        """Zero the LSTM state of the rows in ``mask`` (bool (B,) or indices), or of all rows."""
        if mask is None:
            self.h.zero_(), self.c.zero_()
        else:
            self.h[:, mask] = 0.0
            self.c[:, mask] = 0.0

    @torch.inference_mode()
    def act(self, obs: torch.Tensor) -> torch.Tensor:
        actions, self.h, self.c = self.actor(obs.float().to(self.device), self.h, self.c)
        return actions


class OnnxPolicy(Policy):
    def __init__(self, path: Path, batch: int = 1, num_threads: int = 1):
        if not Path(path).is_file():
            raise ReasanError(f"ONNX model {str(path)!r} not found; export one with reasan-export RUN --out DIR")
        options = ort.SessionOptions()
        options.intra_op_num_threads = num_threads
        self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        meta = self.session.get_modelmeta().custom_metadata_map
        if METADATA_KEY not in meta:
            raise ReasanError(f"{str(path)!r} has no reasan metadata; export it with reasan-export")
        self.metadata = json.loads(meta[METADATA_KEY])
        self.family = self.metadata["family"]
        self.obs_dim = self.metadata["obs_dim"]
        self.num_actions = self.metadata["num_actions"]
        layers, _, hidden = self.session.get_inputs()[1].shape  # h_in: (num_layers, batch, hidden)
        self.h = np.zeros((layers, batch, hidden), np.float32)
        self.c = np.zeros_like(self.h)

    def reset(self, mask: torch.Tensor | None = None) -> None:
        if mask is None:
            self.h[:] = 0.0
            self.c[:] = 0.0
        else:
            rows = mask.cpu().numpy()
            self.h[:, rows] = 0.0
            self.c[:, rows] = 0.0

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs.detach().float().cpu().numpy()
        if not np.isfinite(x).all():
            raise ReasanError("non-finite observation passed to the policy; check the sensor inputs")
        actions, self.h, self.c = self.session.run(None, {"obs": x, "h_in": self.h, "c_in": self.c})
        return torch.from_numpy(actions)


def load_policy(path: Path, batch: int = 1, device: str | torch.device = "cpu") -> Policy:
    """An OnnxPolicy for .onnx files (CPU), else a TorchPolicy on ``device`` from a checkpoint, policy.pt
    or run folder."""
    path = Path(path)
    if path.is_dir() and (path / "policy.onnx").is_file():
        path = path / "policy.onnx"
    if path.suffix == ".onnx":
        return OnnxPolicy(path, batch)
    if not path.exists():
        raise ReasanError(f"policy {str(path)!r} not found; give a .onnx file, a checkpoint or a run folder")
    return TorchPolicy(path, batch, device)
