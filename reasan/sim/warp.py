"""GPU backend of BatchedSim on mujoco_warp (also runs on warp's CPU device, for tests).

State lives in warp arrays; torch tensors are zero-copy views (float32). One ``step`` is the PD
kernel + ``mujoco_warp.step`` per substep, captured once as a CUDA graph on CUDA devices. Contact and
constraint buffers are sized per world; mujoco_warp only prints its overflows, so we mask its
warnings, read its per-world overflow bits after every step and report those worlds as unstable (the
env resets them and counts them).
"""

from __future__ import annotations

import dataclasses
import warnings

import mujoco
import numpy as np
import torch

from reasan.devices import import_warp, require_warp_backend, warp_device
from reasan.errors import ReasanError
from reasan.sim import mujoco_log
from reasan.sim.batched import BatchedSim, PdJoints, contact_sensor_layout

wp = import_warp()  # before anything initialises warp: no banner, no per-module compile lines
try:
    import mujoco_warp as mjw
except ImportError:  # reported by WarpSim when asked for
    mjw = wp = None

_EAGER = object()
"""WarpSim._graphs entry of a launch that could not be captured."""
PER_WORLD_MODEL_FIELDS = ("body_mass", "body_inertia", "body_ipos", "geom_friction", "geom_size", "geom_pos",
                          "geom_aabb", "geom_rbound")
"""Model fields given one value per world (domain randomisation)."""


def _memory_overflow_bits() -> int:
    o = mjw.OverflowType
    return int(o.ALL & ~o.ITERATIONS & ~o.LS_ITERATIONS)


if wp is not None:

    @wp.kernel
    def _pd_kernel(
        qpos: wp.array2d(dtype=wp.float32), qvel: wp.array2d(dtype=wp.float32), target: wp.array2d(dtype=wp.float32),
        kp: wp.array2d(dtype=wp.float32), kd: wp.array2d(dtype=wp.float32), strength: wp.array2d(dtype=wp.float32),
        qpos_index: wp.array(dtype=wp.int32), dof_index: wp.array(dtype=wp.int32), act_index: wp.array(dtype=wp.int32),
        torque_limit: wp.float32, velocity_limit: wp.float32,
        ctrl: wp.array2d(dtype=wp.float32), torque_out: wp.array2d(dtype=wp.float32),
    ):
        # same law as reasan.sim.actuator.pd_torque + dc_motor_clip
        w, j = wp.tid()
        q = qpos[w, qpos_index[j]]
        qd = qvel[w, dof_index[j]]
        tau = strength[w, j] * (kp[w, j] * (target[w, j] - q) - kd[w, j] * qd)
        qdc = wp.clamp(qd, -2.0 * velocity_limit, 2.0 * velocity_limit)
        upper = wp.min(torque_limit * (1.0 - qdc / velocity_limit), torque_limit)
        lower = wp.max(torque_limit * (-1.0 - qdc / velocity_limit), -torque_limit)
        tau = wp.min(wp.max(tau, lower), upper)
        ctrl[w, act_index[j]] = tau
        torque_out[w, j] = tau

    @wp.kernel
    def _contact_max_kernel(
        sensordata: wp.array2d(dtype=wp.float32), force_adr: wp.array(dtype=wp.int32),
        force_max: wp.array2d(dtype=wp.float32),
    ):
        w, b = wp.tid()
        a = force_adr[b]
        f = wp.vec3(sensordata[w, a], sensordata[w, a + 1], sensordata[w, a + 2])
        force_max[w, b] = wp.max(force_max[w, b], wp.length(f))


def _warp_arrays(data) -> list:
    """Every warp array of a mujoco_warp Data, those of its nested structs (contacts, constraints) included."""
    arrays = []
    for f in dataclasses.fields(data):
        value = getattr(data, f.name)
        if isinstance(value, wp.array):
            arrays.append(value)
        elif dataclasses.is_dataclass(value):
            arrays.extend(_warp_arrays(value))
    return arrays


class WarpSim(BatchedSim):
    backend = "warp"

    def __init__(self, model: mujoco.MjModel, num_worlds: int, joints: PdJoints, device: str | torch.device = "cuda",
                 nconmax: int | None = None, njmax: int | None = None):
        self.device = require_warp_backend(device)
        self._wp_device = warp_device(self.device)
        wp.init()
        mujoco_log.install()  # its host-side MuJoCo calls warn into logging, not ./MUJOCO_LOG.TXT
        self.model = model
        self.num_worlds = num_worlds
        self.joints = joints
        self.contact_body_names, force_adr = contact_sensor_layout(model)
        # a geom on a height field makes up to 4 contacts (one on a plane): room for feet and calves on terrain
        terrain = model.nhfield > 0
        host = mujoco.MjData(model)
        mujoco.mj_forward(model, host)
        nconmax = max(nconmax or (64 if terrain else 24), host.ncon)  # put_data needs room for the host's contacts
        njmax = max(njmax or (256 if terrain else 96), host.nefc)
        n_j = len(joints.qpos_index)
        with wp.ScopedDevice(self._wp_device):
            self._m = mjw.put_model(model, batch_sizes={name: num_worlds for name in PER_WORLD_MODEL_FIELDS})
            self._m.opt.warn_overflow = 0  # overflows are read from d.overflow below, per world
            self._d = mjw.put_data(model, host, nworld=num_worlds, nconmax=nconmax, njmax=njmax)
            self._target = wp.zeros((num_worlds, n_j), dtype=wp.float32)
            self._kp = wp.ones((num_worlds, n_j), dtype=wp.float32)
            self._kd = wp.ones((num_worlds, n_j), dtype=wp.float32)
            self._strength = wp.ones((num_worlds, n_j), dtype=wp.float32)
            self._torque = wp.zeros((num_worlds, n_j), dtype=wp.float32)
            self._force_max = wp.zeros((num_worlds, len(self.contact_body_names)), dtype=wp.float32)
            self._qpos_index = wp.array(joints.qpos_index.astype(np.int32))
            self._dof_index = wp.array(joints.dof_index.astype(np.int32))
            self._act_index = wp.array(joints.actuator_index.astype(np.int32))
            self._force_adr = wp.array(force_adr.astype(np.int32))
        d, t = self._d, wp.to_torch
        self.qpos, self.qvel, self.ctrl = t(d.qpos), t(d.qvel), t(d.ctrl)
        self.xfrc_applied, self.mocap_pos, self.mocap_quat = t(d.xfrc_applied), t(d.mocap_pos), t(d.mocap_quat)
        self.sensordata, self.body_pos_w, self.body_quat_w = t(d.sensordata), t(d.xpos), t(d.xquat)
        self.kp, self.kd, self.motor_strength = t(self._kp), t(self._kd), t(self._strength)
        self.applied_torque, self.contact_force_max_n = t(self._torque), t(self._force_max)
        self._overflow = t(d.overflow)
        self._fields = {name: t(getattr(self._m, name)) for name in PER_WORLD_MODEL_FIELDS}
        with wp.ScopedDevice(self._wp_device):
            self._reset_mask = wp.zeros(num_worlds, dtype=wp.bool)  # one buffer: a captured reset reads it
        self._reset_mask_t = t(self._reset_mask)
        self._graph_key = None
        self._graph = None
        self.use_graphs = self.device.type == "cuda"
        """Replay reset and forward as CUDA graphs: launched one kernel at a time, mujoco_warp's Python side costs
        several ms of host time per call, every env step at thousands of worlds (resets are that frequent)."""
        self._graphs: dict[str, object] = {}

    def _launch_substeps(self, nsubsteps: int, contact_history: int) -> None:
        n_j = len(self.joints.qpos_index)
        self._force_max.zero_()
        for sub in range(nsubsteps):
            wp.launch(_pd_kernel, dim=(self.num_worlds, n_j), inputs=[
                self._d.qpos, self._d.qvel, self._target, self._kp, self._kd, self._strength,
                self._qpos_index, self._dof_index, self._act_index,
                float(self.joints.torque_limit_nm), float(self.joints.velocity_limit_rad_s),
                self._d.ctrl, self._torque])
            mjw.step(self._m, self._d)
            if sub >= nsubsteps - contact_history:
                wp.launch(_contact_max_kernel, dim=(self.num_worlds, len(self.contact_body_names)),
                          inputs=[self._d.sensordata, self._force_adr, self._force_max])

    def _compile_substeps(self, nsubsteps: int, contact_history: int) -> None:
        """Launch the substeps once so that warp compiles their kernels before a graph capture (which records
        launches and cannot compile), then put every array back: the warm-up must not advance the worlds."""
        arrays = _warp_arrays(self._d) + [self._torque, self._force_max]
        saved = [wp.clone(a) for a in arrays]
        self._launch_substeps(nsubsteps, contact_history)
        for array, copy in zip(arrays, saved):
            wp.copy(array, copy)

    def step(self, joint_targets_rad: torch.Tensor, nsubsteps: int, contact_history: int) -> torch.Tensor:
        wp.to_torch(self._target).copy_(joint_targets_rad)
        self._overflow.zero_()
        with wp.ScopedDevice(self._wp_device):
            if self.device.type != "cuda":
                self._launch_substeps(nsubsteps, contact_history)
            else:
                key = (nsubsteps, contact_history)
                if self._graph_key != key:
                    self._compile_substeps(nsubsteps, contact_history)
                    with wp.ScopedCapture() as capture:
                        self._launch_substeps(nsubsteps, contact_history)
                    self._graph, self._graph_key = capture.graph, key
                wp.capture_launch(self._graph)
        overflow = (self._overflow & _memory_overflow_bits()) != 0
        finite = torch.isfinite(self.qpos).all(dim=1) & torch.isfinite(self.qvel).all(dim=1)
        return overflow | ~finite

    def _run(self, name: str, launch) -> None:
        """``launch()`` on this sim's device; with use_graphs, as a CUDA graph captured at its first call (launched
        once before the capture, which records launches and cannot compile: only for launches that may repeat)."""
        with wp.ScopedDevice(self._wp_device):
            if not self.use_graphs:
                launch()
                return
            graph = self._graphs.get(name)
            if graph is None:
                launch()
                try:
                    with wp.ScopedCapture() as capture:
                        launch()
                except RuntimeError as err:  # a launch that cannot be captured still runs, one kernel at a time
                    warnings.warn(f"mujoco_warp {name} runs without a CUDA graph: {err}", RuntimeWarning, stacklevel=3)
                    self._graphs[name] = _EAGER
                    return
                graph = self._graphs[name] = capture.graph
            if graph is _EAGER:
                launch()
            else:
                wp.capture_launch(graph)

    def reset(self, world_ids: torch.Tensor) -> None:
        mask = self._reset_mask_t
        mask.zero_()
        mask.index_fill_(0, world_ids.to(self.device), True)
        self._run("reset", lambda: mjw.reset_data(self._m, self._d, reset=self._reset_mask))  # resetting twice is once
        self.contact_force_max_n.masked_fill_(mask[:, None], 0.0)  # a boolean index would wait for the device
        self.applied_torque.masked_fill_(mask[:, None], 0.0)

    def forward(self, world_ids: torch.Tensor | None = None) -> None:
        self._run("forward", lambda: mjw.forward(self._m, self._d))  # all worlds: a subset would cost a host round trip

    def model_field(self, name: str) -> torch.Tensor:
        if name not in self._fields:
            raise ReasanError(f"model field {name!r} is not per-world on the warp backend; "
                              f"per-world fields: {', '.join(PER_WORLD_MODEL_FIELDS)}")
        return self._fields[name]

    def commit_model_fields(self) -> None:
        with wp.ScopedDevice(self._wp_device):
            mjw.set_const(self._m, self._d)

    def world_model_data(self, world: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """A host copy of one world (shared model fields; per-world fields of that world), for rendering."""
        data = mujoco.MjData(self.model)
        mjw.get_data_into(data, self.model, self._d, world_id=world)
        mujoco.mj_forward(self.model, data)
        return self.model, data
