"""CpuSim (mujoco.batch.Batch) under the explicit PD law: standing, torque bookkeeping, instability, resets."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from reasan.geometry import quat_rotate_inverse
from reasan.robots.go2 import go2
from reasan.sim import make_sim, resolve_backend
from reasan.sim.actuator import dc_motor_clip, pd_torque
from reasan.sim.cpu import CpuSim
from reasan.tasks.loco import go2_pd_joints

Q0 = torch.from_numpy(go2.DEFAULT_JOINT_POS_RAD)


@pytest.fixture(scope="module")
def model():
    return go2.load_model()


def make(model, n=2) -> CpuSim:
    sim = CpuSim(model, n, go2_pd_joints(model), num_threads=1)
    sim.kp.fill_(go2.KP_NOMINAL)
    sim.kd.fill_(go2.KD_NOMINAL)
    sim.motor_strength.fill_(1.0)
    return sim


def place_standing(sim: CpuSim, height=0.30):
    idx = torch.from_numpy(sim.joints.qpos_index)
    sim.qpos[:, 0:2] = 0.0
    sim.qpos[:, 2] = height
    sim.qpos[:, 3:7] = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=torch.float64)
    sim.qpos[:, idx] = Q0
    sim.qvel[:] = 0.0
    sim.forward()


def projected_gravity(sim):
    g = torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64).expand(sim.num_worlds, 3)
    return quat_rotate_inverse(sim.qpos[:, 3:7], g)


def test_go2_stands_two_seconds_under_pd(model):
    sim = make(model, 2)
    place_standing(sim, 0.30)
    base = sim.contact_body_names.index("base")
    feet = [sim.contact_body_names.index(f) for f in go2.FOOT_BODIES]
    targets = Q0.expand(2, 12)
    for _ in range(100):  # 100 policy steps x 4 substeps x 5 ms = 2 s
        unstable = sim.step(targets, go2.DECIMATION, go2.DECIMATION)
        assert not unstable.any()
        assert (sim.qpos[:, 2] > 0.2).all()
        assert (projected_gravity(sim)[:, 2] < -0.9).all()
        assert (sim.contact_force_max_n[:, base] == 0.0).all()
    # settled: all four feet carry the weight, the base has come to rest
    total_weight = float(model.body_mass.sum()) * 9.81
    foot_force = sim.contact_force_max_n[:, feet]
    assert (foot_force > 5.0).all()
    assert foot_force.sum(dim=1).numpy() == pytest.approx([total_weight] * 2, rel=0.1)
    assert sim.qvel[:, 0:6].abs().max() < 0.05
    # joints hold near the default pose (gravity sag of tau/kp only, ~0.2 rad at the calves)
    q = sim.qpos[:, torch.from_numpy(sim.joints.qpos_index)]
    assert (q - Q0).abs().max() < 0.25


def test_applied_torque_equals_formula_single_substep(model):
    sim = make(model, 3)
    place_standing(sim, 0.6)  # in the air
    g = torch.Generator().manual_seed(0)
    dof = torch.from_numpy(sim.joints.dof_index)
    qpos_idx = torch.from_numpy(sim.joints.qpos_index)
    sim.qvel[:, dof] = 40.0 * (2 * torch.rand(3, 12, generator=g, dtype=torch.float64) - 1)
    sim.kp.uniform_(30.0, 40.0, generator=g)
    sim.kd.uniform_(0.4, 0.6, generator=g)
    sim.motor_strength.uniform_(0.9, 1.1, generator=g)
    targets = Q0 + 1.5 * (2 * torch.rand(3, 12, generator=g, dtype=torch.float64) - 1)
    q, qd = sim.qpos[:, qpos_idx].clone(), sim.qvel[:, dof].clone()
    sim.step(targets, 1, 1)
    expected = dc_motor_clip(pd_torque(targets, q, qd, sim.kp, sim.kd, sim.motor_strength), qd,
                             go2.TORQUE_LIMIT_NM, go2.VELOCITY_LIMIT_RAD_S)
    torch.testing.assert_close(sim.applied_torque, expected)
    # the torque reaches the named joints' actuators
    torch.testing.assert_close(sim.ctrl[:, torch.from_numpy(sim.joints.actuator_index)], expected)
    # saturation happened for some joints, and the envelope holds
    raw = pd_torque(targets, q, qd, sim.kp, sim.kd, sim.motor_strength)
    assert (raw != expected).any()
    assert sim.applied_torque.abs().max() <= go2.TORQUE_LIMIT_NM


def test_applied_torque_is_last_substep_of_decimated_step(model):
    """A 4-substep step reports the torque computed from the state before its last substep."""
    a, b = make(model, 2), make(model, 2)
    dof = torch.from_numpy(a.joints.dof_index)
    qpos_idx = torch.from_numpy(a.joints.qpos_index)
    g = torch.Generator().manual_seed(3)
    vel = 20.0 * torch.randn(2, 12, generator=g, dtype=torch.float64)
    targets = Q0 + 0.8 * torch.randn(2, 12, generator=g, dtype=torch.float64)
    for sim in (a, b):
        place_standing(sim, 0.5)
        sim.qvel[:, dof] = vel
    a.step(targets, 4, 4)
    for _ in range(3):
        b.step(targets, 1, 1)
    q, qd = b.qpos[:, qpos_idx].clone(), b.qvel[:, dof].clone()
    b.step(targets, 1, 1)
    torch.testing.assert_close(a.qpos, b.qpos)  # same physics
    expected = dc_motor_clip(pd_torque(targets, q, qd, a.kp, a.kd, a.motor_strength), qd,
                             go2.TORQUE_LIMIT_NM, go2.VELOCITY_LIMIT_RAD_S)
    torch.testing.assert_close(a.applied_torque, expected)
    # DC envelope at the pre-substep speed
    qdc = qd.clamp(-60.0, 60.0)
    assert (a.applied_torque <= torch.clamp(23.5 * (1 - qdc / 30.0), max=23.5) + 1e-9).all()
    assert (a.applied_torque >= torch.clamp(23.5 * (-1 - qdc / 30.0), min=-23.5) - 1e-9).all()


def test_nan_state_reports_only_that_world_unstable(model):
    sim = make(model, 3)
    place_standing(sim, 0.30)
    sim.qvel[1] = float("nan")
    unstable = sim.step(Q0.expand(3, 12), 4, 3)
    assert unstable.tolist() == [False, True, False]
    assert torch.isfinite(sim.qpos[[0, 2]]).all()
    # a later clean step of the same worlds is not reported again
    sim.reset(torch.tensor([1]))
    place_standing(sim, 0.30)
    assert not sim.step(Q0.expand(3, 12), 4, 3).any()


def test_instability_reported_again_after_reset(model):
    sim = make(model, 2)
    for _ in range(2):
        place_standing(sim, 0.30)
        sim.qvel[0] = float("nan")
        assert sim.step(Q0.expand(2, 12), 4, 3).tolist() == [True, False]
        sim.reset(torch.tensor([0]))


def test_mujoco_warnings_go_to_logging_and_the_run_summary_not_the_working_folder(model, tmp_path, monkeypatch,
                                                                                  caplog, capsys):
    """MuJoCo wrote MUJOCO_LOG.TXT into the user's working folder whenever a world went unstable."""
    import logging

    from reasan.cli import user_errors
    from reasan.sim import mujoco_log

    monkeypatch.chdir(tmp_path)

    @user_errors
    def run(argv=None):  # a CLI whose run makes two worlds unstable
        sim = make(model, 3)
        place_standing(sim, 0.30)
        sim.qvel[[0, 2]] = float("nan")
        return sim.step(Q0.expand(3, 12), 4, 3)

    with caplog.at_level(logging.DEBUG, logger="reasan.mujoco"):
        assert run([]).tolist() == [True, False, True]
    assert list(tmp_path.iterdir()) == []
    records = [r for r in caplog.records if r.name == "reasan.mujoco"]
    assert len(records) == 2 and "Nan, Inf or huge value" in records[0].getMessage()
    assert [r.levelno for r in records] == [logging.WARNING, logging.DEBUG]  # the first is shown, all are counted
    assert mujoco_log.warnings_seen()[0] == 2
    assert capsys.readouterr().out.startswith("MuJoCo warned 2 time(s) (first: Nan, Inf or huge value")


def test_inf_qpos_reported_unstable(model):
    sim = make(model, 2)
    place_standing(sim, 0.30)
    sim.qpos[0, 2] = float("inf")
    assert sim.step(Q0.expand(2, 12), 1, 1).tolist() == [True, False]


def test_reset_restores_model_defaults(model):
    sim = make(model, 2)
    place_standing(sim, 0.30)
    sim.xfrc_applied[:, 1, 2] = 10.0
    sim.step(Q0.expand(2, 12) + 0.3, 4, 3)
    assert sim.applied_torque.abs().sum() > 0
    sim.reset(torch.tensor([0]))
    np.testing.assert_allclose(sim.qpos[0].numpy(), model.qpos0)
    assert (sim.qvel[0] == 0).all()
    assert (sim.applied_torque[0] == 0).all() and (sim.applied_torque[1] != 0).any()
    assert (sim.xfrc_applied[0] == 0).all() and sim.xfrc_applied[1, 1, 2] == 10.0
    assert not np.allclose(sim.qpos[1].numpy(), model.qpos0)


def test_state_views_are_zero_copy(model):
    sim = make(model, 2)
    sim.qpos[1, 0] = 3.0
    sim.forward(torch.tensor([1]))
    base = sim.body_index("base")
    assert float(sim.body_pos_w[1, base, 0]) == pytest.approx(3.0)
    assert float(sim.body_pos_w[0, base, 0]) == pytest.approx(0.0)


def test_model_field_is_per_world(model):
    sim = make(model, 2)
    base = sim.body_index("base")
    mass = sim.model_field("body_mass")
    assert mass.shape == (2, model.nbody)
    mass[1, base] += 3.0
    sim.commit_model_fields()
    again = sim.model_field("body_mass")
    assert float(again[0, base]) == pytest.approx(model.body_mass[base])
    assert float(again[1, base]) == pytest.approx(model.body_mass[base] + 3.0)
    # the heavier world sinks a little further under the same PD law
    place_standing(sim, 0.30)
    for _ in range(50):
        sim.step(Q0.expand(2, 12), 4, 4)
    assert float(sim.qpos[1, 2]) < float(sim.qpos[0, 2])


def test_make_sim_and_backends(model):
    sim = make_sim(model, 2, go2_pd_joints(model), backend="cpu", num_threads=1)
    assert isinstance(sim, CpuSim) and sim.num_worlds == 2 and sim.backend == "cpu"
    assert sim.qpos.shape == (2, model.nq) and sim.qvel.shape == (2, model.nv)
    with pytest.raises(ValueError, match="unknown sim backend"):
        resolve_backend("nope")
    if not torch.cuda.is_available():
        assert resolve_backend(None) == "cpu"


def test_sensor_slice_and_contact_layout(model):
    sim = make(model, 1)
    sl = sim.sensor_slice("contact_base")
    assert sl.stop - sl.start == 4
    assert sim.contact_force_max_n.shape == (1, len(go2.CONTACT_BODIES))
    assert math.isfinite(float(sim.sensordata.sum()))
