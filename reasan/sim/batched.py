"""The BatchedSim interface: N worlds of one MjModel stepped under an explicit PD law."""

from __future__ import annotations

import abc
import contextlib
import importlib.util
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

BACKENDS = ("cpu", "warp")


@dataclass(frozen=True)
class PdJoints:
    """Where the PD-driven joints live in the model (all in policy joint order, shape (num_joints,))."""

    qpos_index: np.ndarray
    dof_index: np.ndarray
    actuator_index: np.ndarray
    torque_limit_nm: float
    velocity_limit_rad_s: float


class BatchedSim(abc.ABC):
    """N worlds of one MjModel.

    State tensors are views of the backend's memory (no copies), shape (num_worlds, ...):
    ``qpos`` (N, nq), ``qvel`` (N, nv), ``xfrc_applied`` (N, nbody, 6), ``mocap_pos`` (N, nmocap, 3),
    ``mocap_quat`` (N, nmocap, 4, wxyz); writes take effect at the next step.
    Derived tensors describe the state before the last physics substep (as ``mj_step``):
    ``sensordata`` (N, nsensordata), ``body_pos_w`` (N, nbody, 3), ``body_quat_w`` (N, nbody, 4).

    ``step`` holds the joint targets for ``nsubsteps`` physics steps and recomputes the PD torque of
    :mod:`reasan.sim.actuator` every substep with the per-world gains ``kp``, ``kd`` and
    ``motor_strength`` (N, num_joints). After a step, ``applied_torque`` (N, num_joints) holds the
    last substep's torque and ``contact_force_max_n`` (N, num_contact_bodies) the largest net contact
    force norm of each sensed body over the substeps counted by ``contact_history``.
    """

    backend: str
    model: mujoco.MjModel
    num_worlds: int
    device: torch.device
    joints: PdJoints
    contact_body_names: tuple[str, ...]

    qpos: torch.Tensor
    qvel: torch.Tensor
    xfrc_applied: torch.Tensor
    mocap_pos: torch.Tensor
    mocap_quat: torch.Tensor
    sensordata: torch.Tensor
    body_pos_w: torch.Tensor
    body_quat_w: torch.Tensor

    kp: torch.Tensor
    kd: torch.Tensor
    motor_strength: torch.Tensor
    applied_torque: torch.Tensor
    contact_force_max_n: torch.Tensor

    @abc.abstractmethod
    def step(self, joint_targets_rad: torch.Tensor, nsubsteps: int, contact_history: int) -> torch.Tensor:
        """Advance every world by nsubsteps physics steps; return a bool (N,) mask of worlds whose
        state became non-finite or unstable (MuJoCo's bad-qacc/qpos/qvel warnings). Those worlds
        must be reset by the caller; their state is undefined until then."""

    @abc.abstractmethod
    def reset(self, world_ids: torch.Tensor) -> None:
        """Reset the given worlds (int64 (k,)) to the model's default state; write qpos/qvel after,
        then call ``forward`` on them."""

    @abc.abstractmethod
    def forward(self, world_ids: torch.Tensor | None = None) -> None:
        """Recompute derived quantities (sensors, body poses) of the given worlds from their state."""

    @abc.abstractmethod
    def model_field(self, name: str) -> torch.Tensor:
        """Writeable per-world view (N, ...) of an MjModel field such as ``body_mass`` or
        ``geom_friction``; call ``commit_model_fields`` after writing fields that derived
        constants depend on (masses, inertias)."""

    @abc.abstractmethod
    def commit_model_fields(self) -> None:
        """Recompute model constants that depend on per-world fields (mj_setConst)."""

    def env_step_context(self) -> contextlib.AbstractContextManager:
        """Context for one env step (physics + the env's tensor work); backends tune threads here."""
        return contextlib.nullcontext()

    def sensor_slice(self, name: str) -> slice:
        """Columns of ``sensordata`` that hold the named sensor."""
        sensor = self.model.sensor(name)
        adr = int(sensor.adr[0])
        return slice(adr, adr + int(sensor.dim[0]))

    def body_index(self, name: str) -> int:
        return int(self.model.body(name).id)


def contact_sensor_layout(model: mujoco.MjModel) -> tuple[tuple[str, ...], np.ndarray]:
    """Bodies with a 'found force' net-contact sensor named ``contact_<body>`` and the sensordata
    column of each sensor's force x component, in sensor order."""
    names, force_adr = [], []
    for i in range(model.nsensor):
        if model.sensor_type[i] != mujoco.mjtSensor.mjSENS_CONTACT:
            continue
        name = model.sensor(i).name
        if not name.startswith("contact_") or model.sensor_dim[i] != 4:
            raise ValueError(f"contact sensor {name!r} must be named contact_<body> with data='found force'")
        names.append(name.removeprefix("contact_"))
        force_adr.append(int(model.sensor_adr[i]) + 1)
    return tuple(names), np.array(force_adr, dtype=np.int64)


def resolve_backend(backend: str | None) -> str:
    """A valid backend name; None picks the fastest one available here."""
    if backend is None:
        return "warp" if _warp_usable() else "cpu"
    if backend not in BACKENDS:
        raise ValueError(f"unknown sim backend {backend!r}; valid backends: {', '.join(BACKENDS)}")
    return backend


def make_sim(
    model: mujoco.MjModel, num_worlds: int, joints: PdJoints, backend: str | None = None,
    device: str | torch.device = "cpu", num_threads: int = 0,
) -> BatchedSim:
    """Build a BatchedSim of ``num_worlds`` copies of ``model`` on the chosen backend."""
    backend = resolve_backend(backend)
    if backend == "cpu":
        from reasan.sim.cpu import CpuSim

        return CpuSim(model, num_worlds, joints, num_threads=num_threads)
    from reasan.sim.warp import WarpSim

    return WarpSim(model, num_worlds, joints, device=device)


def _warp_usable() -> bool:
    return torch.cuda.is_available() and importlib.util.find_spec("mujoco_warp") is not None
