"""CPU backend of BatchedSim on MuJoCo's thread-pooled ``mujoco.batch.Batch``.

The batch keeps one state row per world and steps them on a thread pool with the GIL released;
torch tensors here are zero-copy views of its float64 arrays.
"""

from __future__ import annotations

import contextlib
import warnings

import mujoco
import numpy as np
import torch
from mujoco import batch as mj_batch

from reasan.sim import mujoco_log
from reasan.sim.actuator import dc_motor_clip, pd_torque
from reasan.sim.batched import BatchedSim, PdJoints, contact_sensor_layout

_UNSTABLE_WARNINGS = [
    int(mujoco.mjtWarning.mjWARN_BADQACC),
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
]


class CpuSim(BatchedSim):
    backend = "cpu"

    def __init__(self, model: mujoco.MjModel, num_worlds: int, joints: PdJoints, num_threads: int = 0):
        mujoco_log.install()  # not ./MUJOCO_LOG.TXT
        self.model = model
        self.num_worlds = num_worlds
        self.device = torch.device("cpu")
        self.joints = joints
        self._batch = mj_batch.Batch(model, num_worlds, nthread=num_threads)
        self.num_threads = self._batch.nthread
        view = lambda name: torch.from_numpy(self._batch.bind(name))  # noqa: E731
        self.qpos = view("qpos")
        self.qvel = view("qvel")
        self.ctrl = view("ctrl")
        self.xfrc_applied = view("xfrc_applied")
        self.mocap_pos = view("mocap_pos")
        self.mocap_quat = view("mocap_quat")
        with warnings.catch_warnings():  # derived fields are read-only live arrays; we only read them
            warnings.simplefilter("ignore", UserWarning)
            self.sensordata = view("sensordata")
            self.body_pos_w = view("xpos")
            self.body_quat_w = view("xquat")
        self._batch.forward()

        self._qpos_idx = torch.from_numpy(joints.qpos_index)
        self._dof_idx = torch.from_numpy(joints.dof_index)
        self._act_idx = torch.from_numpy(joints.actuator_index)
        n_j = len(joints.qpos_index)
        ones = torch.ones(num_worlds, n_j, dtype=torch.float64)
        self.kp, self.kd, self.motor_strength = ones.clone(), ones.clone(), ones.clone()
        self.applied_torque = torch.zeros(num_worlds, n_j, dtype=torch.float64)

        self.contact_body_names, force_adr = contact_sensor_layout(model)
        force_cols = force_adr[:, None] + np.arange(3)[None, :]
        self._contact_cols = torch.from_numpy(force_cols.reshape(-1))
        self.contact_force_max_n = torch.zeros(num_worlds, len(self.contact_body_names), dtype=torch.float64)
        self._warnings_seen = self._unstable_warning_count()
        self._world_views: dict[int, tuple[mujoco.MjModel, mujoco.MjData]] = {}

    def _unstable_warning_count(self) -> np.ndarray:
        return self._batch.warning[:, _UNSTABLE_WARNINGS, 1].sum(axis=1)

    def _contact_force_norm(self) -> torch.Tensor:
        forces = self.sensordata[:, self._contact_cols].view(self.num_worlds, -1, 3)
        return torch.linalg.vector_norm(forces, dim=-1)

    def step(self, joint_targets_rad: torch.Tensor, nsubsteps: int, contact_history: int) -> torch.Tensor:
        target = joint_targets_rad.to(torch.float64)
        failed = torch.zeros(self.num_worlds, dtype=torch.bool)
        self.contact_force_max_n.zero_()
        for sub in range(nsubsteps):
            qd = self.qvel[:, self._dof_idx]
            tau = pd_torque(target, self.qpos[:, self._qpos_idx], qd, self.kp, self.kd, self.motor_strength)
            tau = dc_motor_clip(tau, qd, self.joints.torque_limit_nm, self.joints.velocity_limit_rad_s)
            self.ctrl[:, self._act_idx] = tau
            try:
                self._batch.step()
            except mj_batch.SimulationError as err:  # those worlds kept their previous state
                failed[torch.from_numpy(np.asarray(err.ids))] = True
            if sub >= nsubsteps - contact_history:
                torch.maximum(self.contact_force_max_n, self._contact_force_norm(), out=self.contact_force_max_n)
        self.applied_torque.copy_(tau)
        warnings = self._unstable_warning_count()
        failed |= torch.from_numpy(warnings > self._warnings_seen)
        self._warnings_seen = warnings
        failed |= ~torch.isfinite(self.qpos).all(dim=1) | ~torch.isfinite(self.qvel).all(dim=1)
        return failed

    def reset(self, world_ids: torch.Tensor) -> None:
        ids = world_ids.cpu().numpy().astype(np.int64)
        self._batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._warnings_seen = self._unstable_warning_count()  # reset clears those worlds' warning counters
        self.xfrc_applied[world_ids] = 0.0
        self.contact_force_max_n[world_ids] = 0.0
        self.applied_torque[world_ids] = 0.0

    def forward(self, world_ids: torch.Tensor | None = None) -> None:
        ids = None if world_ids is None else world_ids.cpu().numpy().astype(np.int64)
        self._batch.forward(ids)

    def model_field(self, name: str) -> torch.Tensor:
        return torch.from_numpy(self._batch.expand(name))

    def commit_model_fields(self) -> None:
        self._batch.set_const()

    @contextlib.contextmanager
    def env_step_context(self):
        """torch single-threaded during env steps: its tensors here are small, and its idle OpenMP
        threads would otherwise spin on the cores MuJoCo's pool is stepping (measured 1.6x faster)."""
        previous = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            yield
        finally:
            torch.set_num_threads(previous)

    def world_model_data(self, world: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """One world's model and data with derived fields computed, for rendering.

        The model copy is made once per world: per-world fields change only at start-up."""
        if world not in self._world_views:
            model = self._batch.get_model(world)
            self._world_views[world] = (model, mujoco.MjData(model))
        model, data = self._world_views[world]
        self._batch.get_data(world, data)
        mujoco.mj_forward(model, data)
        return model, data
