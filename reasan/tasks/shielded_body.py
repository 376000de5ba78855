"""The frozen safety shield in the loop of an upper module (nav, the evaluation): ShieldedBody wraps a Body,
and the lineage check warns when the shield was trained against another loco model than the one it drives."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import torch

from reasan.deploy.model_check import check_model
from reasan.deploy.policy import Policy
from reasan.errors import ReasanError
from reasan.interface import NUM_RAYS
from reasan.paths import resolve_model_path
from reasan.policies.frozen import load_frozen
from reasan.tasks.bodies import Body, Contacts, loco_policy_path


def missing_shield_check(shield_model) -> Path:
    """The shield model's resolved path; a one-line error naming how to get one when it is missing."""
    path = resolve_model_path(shield_model)
    if not path.exists():
        raise ReasanError(f"shield model {str(path)!r} not found; train one with reasan-train shield and export it "
                          f"(reasan-export RUN --out models/shield), or set env.shield_model")
    return path


def check_shield_model(shield_model, slot: str) -> None:
    """Raise unless the shield model exists and fits this version's interface (reasan.deploy.model_check)."""
    check_model(loco_policy_path(missing_shield_check(shield_model)), "shield", slot)


class ShieldLineageWarning(UserWarning):
    """The frozen shield was trained against another loco model than the one it drives here."""


def _onnx_metadata(path: Path) -> dict:
    from reasan.artifacts import onnx_metadata

    return onnx_metadata(path)


def _recorded_loco(shield: Path) -> dict | None:
    """{path, sha256, ...} of the loco model a shield records it was trained against, or None if it records none.

    An exported folder's policy.onnx (or export.json) carries a fingerprint taken at export time; a bare
    checkpoint or policy.pt only its env_cfg's loco_model path, fingerprinted as that path is now."""
    from reasan.artifacts import module_fingerprint

    folder = shield if shield.is_dir() else shield.parent
    candidates = [shield] if shield.suffix == ".onnx" else [folder / "policy.onnx", folder / "export.json"]
    for file in candidates:
        if not file.is_file():
            continue
        try:
            meta = _onnx_metadata(file) if file.suffix == ".onnx" else json.loads(file.read_text())
        except Exception:  # noqa: BLE001  a foreign file: fall through to the checkpoint
            continue
        rec = (meta.get("lower_modules") or {}).get("loco")
        if rec is not None:
            return rec
    try:
        from reasan.artifacts import model_metadata, resolve_model_file

        infos = model_metadata(resolve_model_file(loco_policy_path(shield), "policy", "torch"))
        path = (infos.get("env_cfg") or {}).get("loco_model")
    except Exception:  # noqa: BLE001
        return None
    return None if not path else module_fingerprint(resolve_model_path(path))


def shield_loco_mismatch(shield_model, loco_model) -> str | None:
    """A message naming both when the shield's metadata says it was trained against other loco weights than
    loco_model; None when they match or the shield records nothing to compare."""
    from reasan.artifacts import module_fingerprint, sha256_file

    shield, loco = resolve_model_path(shield_model), resolve_model_path(loco_model)
    rec = _recorded_loco(shield)
    if rec is None:
        return None
    ours = module_fingerprint(loco)
    folder = loco if loco.is_dir() else loco.parent
    shas = {ours.get("sha256")} | {sha256_file(folder / n) for n in ("policy.onnx", "policy.pt") if (folder / n).is_file()}
    if (folder / "export.json").is_file():  # the checkpoint the export came from stands for it
        shas.add(json.loads((folder / "export.json").read_text()).get("checkpoint_sha256"))
    shas.discard(None)
    if rec.get("sha256") is not None:
        if rec["sha256"] in shas:
            return None
        return (f"shield model {str(shield)!r} was trained against loco {rec.get('path')!r} (task {rec.get('task')}, "
                f"iteration {rec.get('iteration')}, sha256 {rec['sha256'][:12]}) but env.loco_model is {str(loco)!r} "
                f"(sha256 {str(ours.get('sha256'))[:12]}); the pair is untested")
    if rec.get("path") and resolve_model_path(rec["path"]).resolve() != loco.resolve():
        return (f"shield model {str(shield)!r} was trained against loco {rec['path']!r} (missing, cannot be verified) "
                f"but env.loco_model is {str(loco)!r}")
    return None


class ShieldedBody(Body):
    """The frozen shield over an inner Body: ``step(nav_command)`` feeds the shield [gyro x 0.25, gravity,
    nav command (raw), previous shield action] (noise-free) and the rays last given to ``set_rays`` (the nav
    policy's noisy actor rays), then walks the inner body under the shield's output (which the inner body
    clamps to the loco limits). ``shield_action`` (N, 3) is the last raw shield output.

    State tensors (base_pos_w, ...) are the inner body's; other attributes (pool, loco, ...) forward to it."""

    def __init__(self, inner: Body, shield_model, num_worlds: int, loco_model=None):
        """``shield_model``: a shield model's path, or a shield Policy built already (e.g. the ray CBF)."""
        self.inner = inner
        self.sim = inner.sim
        dev = inner.sim.device
        if isinstance(shield_model, Policy):
            self.shield, loco_model = shield_model, None  # no weights, no lineage to check
        else:
            path = missing_shield_check(shield_model)
            self.shield = load_frozen(loco_policy_path(path), "shield", num_worlds, device=dev,
                                      slot="the frozen shield under the nav policy")
        if hasattr(self.shield, "check_finite"):
            self.shield.check_finite = False  # rays and proprio are finite by construction; skip the sync
        if loco_model is not None:
            message = shield_loco_mismatch(path, loco_model)
            if message:
                warnings.warn(message, ShieldLineageWarning, stacklevel=2)
        self.rays = torch.ones(num_worlds, NUM_RAYS, device=dev)
        self.nav_command = torch.zeros(num_worlds, 3, device=dev)
        self.shield_action = torch.zeros(num_worlds, 3, device=dev)

    def __getattr__(self, name):
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    base_pos_w = property(lambda self: self.inner.base_pos_w)
    base_yaw_rad = property(lambda self: self.inner.base_yaw_rad)
    base_lin_vel_b = property(lambda self: self.inner.base_lin_vel_b)
    base_ang_vel_b = property(lambda self: self.inner.base_ang_vel_b)
    projected_gravity = property(lambda self: self.inner.projected_gravity)

    def set_rays(self, rays: torch.Tensor) -> None:
        """The (N, 180) normalised rays the shield sees at the next step."""
        self.rays = rays

    def shield_proprio(self) -> torch.Tensor:
        """(N, 12) noise-free: gyro x 0.25, projected gravity, the nav command (raw), previous shield action."""
        return torch.cat([self.base_ang_vel_b * 0.25, self.projected_gravity, self.nav_command, self.shield_action], dim=1)

    def reset(self, world_ids, yaw_rad):
        self.inner.reset(world_ids, yaw_rad)
        self.shield.reset(world_ids)
        self.nav_command.index_fill_(0, world_ids, 0.0)
        self.shield_action.index_fill_(0, world_ids, 0.0)

    def step(self, command):
        self.nav_command.copy_(command)
        self.shield_action.copy_(self.shield.act(self.shield_proprio(), self.rays))
        return self.inner.step(self.shield_action)

    def write_obstacles(self, world_ids, layout):
        self.inner.write_obstacles(world_ids, layout)

    def move_obstacles(self, slots, center_xy_m, yaw_rad):
        self.inner.move_obstacles(slots, center_xy_m, yaw_rad)

    def contacts(self, layout) -> Contacts:
        return self.inner.contacts(layout)
