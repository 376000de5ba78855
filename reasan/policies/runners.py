"""Torch-side policy runners: a checkpoint's actor on a device, an exported policy behind torch tensors, and
``load_policy`` that picks one for a path. Tasks (frozen lower modules) and the evaluation use these; the
robot-side runtime (reasan.deploy) runs the same ONNX files with numpy alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from rsl_rl.models import RNNModel
from tensordict import TensorDict

from reasan import config
from reasan.deploy.policy import OnnxPolicy, Policy
from reasan.errors import ReasanError
from reasan.interface import STATE_INPUTS
from reasan.policies.agent import AgentCfg, RayAgentCfg, agent_cfg_type

RAY_FAMILIES = ("shield", "nav")


def build_actor(infos: dict, state_dict: dict | None) -> RNNModel:
    """The rsl-rl actor of a reasan checkpoint, weights loaded, in eval mode on CPU: an RNNModel for
    loco, a RayRNNModel (groups proprio + rays) for the shield and navigation families. With
    ``state_dict=None`` the weights stay at their random initialisation (benchmarks, tests)."""
    from reasan.policies.ray_model import RayRNNModel

    cfg_type = agent_cfg_type(infos["agent_cfg"])
    family = infos.get("family")
    ray = issubclass(cfg_type, RayAgentCfg)
    if (family in RAY_FAMILIES) != ray:
        want = "RayAgentCfg" if family in RAY_FAMILIES else "AgentCfg"
        raise ReasanError(f"checkpoint of family {family!r} holds a {cfg_type.__name__} agent config where {want} "
                          f"is expected; is its family label wrong?")
    # the actor's layout is the ray agent's for every ray config (a distilled student is the same network)
    agent = (RayAgentCfg.to_rsl_rl if ray else AgentCfg.to_rsl_rl)(config.from_dict(cfg_type, infos["agent_cfg"]))
    groups = list(agent["obs_groups"]["actor"])
    dims = infos["obs_dims"]
    missing = [g for g in groups if g not in dims]
    if missing:
        raise ReasanError(f"checkpoint has observation groups {sorted(dims)}; its actor needs {groups} (missing {missing})")
    obs = TensorDict({g: torch.zeros(1, int(dims[g])) for g in groups}, batch_size=[1])
    kwargs = {k: v for k, v in agent["actor"].items() if k != "class_name"}
    model_cls = RayRNNModel if ray else RNNModel
    actor = model_cls(obs, {"actor": groups}, "actor", infos["num_actions"], **kwargs)
    if state_dict is None:
        return actor.eval()
    try:
        actor.load_state_dict(state_dict)
    except RuntimeError as err:
        raise ReasanError(f"checkpoint weights do not match its own config ({str(err).splitlines()[0]})") from None
    return actor.eval()


class TorchPolicy(Policy):
    """A checkpoint's actor on ``device`` with one LSTM state per batch row (also the frozen lower module
    inside an env: reset the rows of the worlds that reset). ``check_finite=False`` skips the NaN/inf check
    (which synchronises a GPU every call)."""

    def __init__(self, path: Path, batch: int = 1, device: str | torch.device = "cpu", check_finite: bool = True):
        from reasan.train.checkpoint import latest_checkpoint, load_checkpoint

        path = latest_checkpoint(path)
        ckpt = load_checkpoint(path)
        infos = ckpt["infos"]
        self.metadata = infos
        self.family = infos["family"]
        self.num_actions = infos["num_actions"]
        self.device = torch.device(device)
        self.batch = batch
        self.check_finite = check_finite
        self.actor = build_actor(infos, ckpt["actor_state_dict"]).as_onnx().eval().to(self.device)
        dummies = self.actor.get_dummy_inputs()
        self.input_dims = {name: int(x.shape[-1]) for name, x in zip(self.actor.input_names, dummies)
                           if name not in STATE_INPUTS}
        self.obs_dim = sum(self.input_dims.values())
        self.h = torch.zeros(self.actor.num_layers, batch, self.actor.hidden_size, device=self.device)
        self.c = torch.zeros_like(self.h)

    def _finite(self, x) -> bool:
        return bool(torch.isfinite(x).all())

    @torch.inference_mode()  # the states were made in inference mode by act()
    def reset(self, mask: torch.Tensor | None = None) -> None:
        """Zero the LSTM state of the rows in ``mask`` (bool (B,) or indices), or of all rows."""
        if mask is None:
            self.h.zero_(), self.c.zero_()
        else:
            self.h[:, mask] = 0.0
            self.c[:, mask] = 0.0

    @torch.inference_mode()
    def act(self, *inputs: torch.Tensor) -> torch.Tensor:
        inputs = tuple(torch.as_tensor(x) for x in inputs)
        self.check_inputs(inputs, finite=self.check_finite)
        actions, self.h, self.c = self.actor(*(x.float().to(self.device) for x in inputs), self.h, self.c)
        return actions


class TorchOnnxPolicy(OnnxPolicy):
    """An exported policy on ONNX Runtime that takes and returns torch tensors (CPU), for the simulator side."""

    def reset(self, mask: torch.Tensor | None = None) -> None:
        super().reset(mask.cpu().numpy() if isinstance(mask, torch.Tensor) else mask)

    def act(self, *inputs: torch.Tensor) -> torch.Tensor:
        arrays = tuple(x.detach().float().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x, np.float32)
                       for x in inputs)
        return torch.from_numpy(super().act(*arrays))


def load_policy(path: Path, batch: int = 1, device: str | torch.device = "cpu") -> Policy:
    """A TorchOnnxPolicy for .onnx files (and exported folders), else a TorchPolicy on ``device`` from a
    checkpoint, policy.pt or run folder (reasan.artifacts.resolve_model_file's precedence)."""
    from reasan.artifacts import resolve_model_file

    file = resolve_model_file(path, "policy")
    if file.suffix == ".onnx":
        return TorchOnnxPolicy(file, batch)
    return TorchPolicy(file, batch, device)
