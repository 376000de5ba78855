"""Run a trained recurrent policy from a checkpoint (torch) or an exported ONNX file (ONNX Runtime).

Both keep one LSTM state per batch row and reset rows on demand; both check their inputs. The loco
policy takes one input, ``act(obs)``; the ray policies (shield, nav) take two, ``act(proprio, rays)``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch
from rsl_rl.models import RNNModel
from tensordict import TensorDict

from reasan.artifacts import onnx_session
from reasan.artifacts import METADATA_KEY
from reasan.errors import ReasanError
from reasan.policies.agent import RayAgentCfg, agent_cfg_type
from reasan import config

STATE_INPUTS = ("h_in", "c_in")
RAY_FAMILIES = ("shield", "nav")


def build_actor(infos: dict, state_dict: dict | None) -> RNNModel:
    """The rsl-rl actor of a reasan checkpoint, weights loaded, in eval mode on CPU: an RNNModel for
    loco, a RayRNNModel (groups proprio + rays) for the shield and navigation families. With
    ``state_dict=None`` the weights stay at their random initialisation (benchmarks, tests)."""
    from reasan.policies.ray_model import RayRNNModel

    cfg_type = agent_cfg_type(infos["agent_cfg"])
    family = infos.get("family")
    if (family in RAY_FAMILIES) != (cfg_type is RayAgentCfg):
        want = "RayAgentCfg" if family in RAY_FAMILIES else "AgentCfg"
        raise ReasanError(f"checkpoint of family {family!r} holds a {cfg_type.__name__} agent config where {want} "
                          f"is expected; is its family label wrong?")
    agent = config.from_dict(cfg_type, infos["agent_cfg"]).to_rsl_rl()
    groups = list(agent["obs_groups"]["actor"])
    dims = infos["obs_dims"]
    missing = [g for g in groups if g not in dims]
    if missing:
        raise ReasanError(f"checkpoint has observation groups {sorted(dims)}; its actor needs {groups} (missing {missing})")
    obs = TensorDict({g: torch.zeros(1, int(dims[g])) for g in groups}, batch_size=[1])
    kwargs = {k: v for k, v in agent["actor"].items() if k != "class_name"}
    model_cls = RayRNNModel if cfg_type is RayAgentCfg else RNNModel
    actor = model_cls(obs, {"actor": groups}, "actor", infos["num_actions"], **kwargs)
    if state_dict is None:
        return actor.eval()
    try:
        actor.load_state_dict(state_dict)
    except RuntimeError as err:
        raise ReasanError(f"checkpoint weights do not match its own config ({str(err).splitlines()[0]})") from None
    return actor.eval()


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
            if finite and not bool((torch.isfinite(x) if isinstance(x, torch.Tensor) else np.isfinite(x)).all()):
                raise ReasanError(f"non-finite observation in input {name!r} of the {self.family} policy; "
                                  f"check the sensor inputs")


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


class OnnxPolicy(Policy):
    """An exported policy on ONNX Runtime (CPU); input names and sizes are read from the session."""

    def __init__(self, path: Path, batch: int = 1, num_threads: int = 1):
        if not Path(path).is_file():
            raise ReasanError(f"ONNX model {str(path)!r} not found; export one with reasan-export RUN --out DIR")
        options = ort.SessionOptions()
        options.intra_op_num_threads = num_threads
        options.inter_op_num_threads = 1
        self.path = Path(path)
        self.session = onnx_session(path, options)
        meta = self.session.get_modelmeta().custom_metadata_map
        if METADATA_KEY not in meta:
            raise ReasanError(f"{str(path)!r} has no reasan metadata; export it with reasan-export")
        self.metadata = json.loads(meta[METADATA_KEY])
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
        layers, _, hidden = inputs["h_in"]  # (num_layers, batch, hidden)
        self.h = np.zeros((layers, batch, hidden), np.float32)
        self.c = np.zeros_like(self.h)

    def reset(self, mask: torch.Tensor | None = None) -> None:
        if mask is None:
            self.h[:] = 0.0
            self.c[:] = 0.0
        else:
            rows = mask.cpu().numpy() if isinstance(mask, torch.Tensor) else np.asarray(mask)
            self.h[:, rows] = 0.0
            self.c[:, rows] = 0.0

    def act_numpy(self, *inputs: np.ndarray) -> np.ndarray:
        """``act`` on float32 numpy arrays (B, size) -> (B, num_actions), without torch conversions."""
        inputs = tuple(np.asarray(x, np.float32) for x in inputs)
        self.check_inputs(inputs)
        feeds = dict(zip(self.input_dims, inputs))
        actions, self.h, self.c = self.session.run(None, {**feeds, "h_in": self.h, "c_in": self.c})
        return actions

    def act(self, *inputs: torch.Tensor) -> torch.Tensor:
        arrays = tuple(x.detach().float().cpu().numpy() if isinstance(x, torch.Tensor) else x for x in inputs)
        return torch.from_numpy(self.act_numpy(*arrays))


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
