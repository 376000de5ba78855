"""The warp backend (on CUDA where present, else on warp's CPU device) agrees with the cpu backend over 1 s of walking."""

import pytest
import torch

pytest.importorskip("mujoco_warp")
from reasan.devices import warp_has_cpu  # noqa: E402

from reasan.robots.go2 import go2  # noqa: E402
from reasan.tasks.loco import LocoEnv  # noqa: E402
from reasan.tasks.loco_cfg import LocoEnvCfg  # noqa: E402


BASE_POS_TOL_M = 1e-4
"""Base position agreement after 1 s; float32 (warp) vs float64 (cpu) drift stays far below this."""
JOINT_TOL_RAD = 1e-3


WARP_DEVICE = "cuda" if torch.cuda.is_available() else "cpu"
if WARP_DEVICE == "cpu" and not warp_has_cpu():
    pytest.skip("this warp install has neither CUDA nor its CPU runtime", allow_module_level=True)


def _env(backend: str) -> LocoEnv:
    cfg = LocoEnvCfg(num_envs=2, backend=backend, sim_device=WARP_DEVICE if backend == "warp" else "cpu", seed=3)
    cfg.domain_rand.enabled = False
    cfg.noise.enabled = False
    return LocoEnv(cfg)


def test_cpu_and_warp_agree_for_one_second():
    cpu, warp = _env("cpu"), _env("warp")
    assert warp.sim.device.type == WARP_DEVICE
    warp.sim.qpos[:] = cpu.sim.qpos.to(warp.sim.qpos)
    warp.sim.qvel[:] = 0.0
    warp.sim.forward()
    gen = torch.Generator().manual_seed(0)
    actions = [0.5 * torch.randn(2, 12, generator=gen) for _ in range(50)]  # 50 policy steps = 1 s
    for a in actions:
        cpu.step(a)
        warp.step(a.to(warp.device))
        assert not warp.episode_length_buf.eq(0).any(), "no episode may end in this rollout"
    q_cpu, q_warp = cpu.sim.qpos.double(), warp.sim.qpos.cpu().double()
    moved = torch.linalg.vector_norm(q_cpu[:, :2], dim=1)
    assert (moved > 1e-3).all(), "the robots must actually move for the comparison to mean anything"
    assert (q_cpu[:, :3] - q_warp[:, :3]).abs().max() < BASE_POS_TOL_M
    assert (q_cpu[:, 7:] - q_warp[:, 7:]).abs().max() < JOINT_TOL_RAD
    assert torch.allclose(cpu.sim.applied_torque.float(), warp.sim.applied_torque.cpu(), atol=1e-2)
    assert torch.allclose(cpu.sim.contact_force_max_n.float(), warp.sim.contact_force_max_n.cpu(), atol=0.5)


def test_warp_reports_nonfinite_worlds():
    warp = _env("warp")
    warp.sim.qvel[1, 0] = float("nan")
    unstable = warp.sim.step(warp.default_joint_pos.expand(2, -1).clone(), 4, 3).cpu()
    assert bool(unstable[1]) and not bool(unstable[0])


def test_the_warm_up_before_a_graph_capture_leaves_the_worlds_as_they_were():
    # On CUDA the first step of each substep count compiles its kernels by launching them once before the capture;
    # that launch must not advance the worlds (it once did: every CUDA run began one policy step ahead).
    warmed, plain = _env("warp"), _env("warp")
    action = 0.5 * torch.randn(2, 12, generator=torch.Generator().manual_seed(1))
    for env in (warmed, plain):
        env.step(action.to(env.device))
    before = warmed.sim.qpos.clone()
    warmed.sim._compile_substeps(go2.DECIMATION, warmed.cfg.contact_history_substeps)
    assert torch.equal(warmed.sim.qpos, before)
    for env in (warmed, plain):
        env.step(action.to(env.device))
    assert torch.equal(warmed.sim.qpos, plain.sim.qpos)
    assert torch.equal(warmed.sim.qvel, plain.sim.qvel)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA graphs need CUDA")
def test_graphed_resets_and_forward_match_eager_ones():
    # Resets and forward replay as CUDA graphs on CUDA; each replay must read the current mask and state.
    graphed, eager = _env("warp"), _env("warp")
    eager.sim.use_graphs = False
    gen = torch.Generator().manual_seed(2)
    for ids in ([0], [1], [0, 1]):  # a new mask at every replay
        action = 0.5 * torch.randn(2, 12, generator=gen)
        for _ in range(5):
            for env in (graphed, eager):
                env.step(action.to(env.device))
        for env in (graphed, eager):
            env.sim.reset(torch.tensor(ids, device=env.device))
            env.sim.qpos[:, 2] += 0.01  # a state the forward must pick up
            env.sim.forward()
        assert torch.equal(graphed.sim.qpos, eager.sim.qpos) and torch.equal(graphed.sim.qvel, eager.sim.qvel)
        assert torch.allclose(graphed.sim.body_pos_w, eager.sim.body_pos_w, atol=1e-6)
        assert torch.allclose(graphed.sim.sensordata, eager.sim.sensordata, atol=1e-5)
    from reasan.sim.warp import _EAGER

    assert set(graphed.sim._graphs) == {"reset", "forward"}  # (the eager env captured its own at construction)
    assert all(g is not _EAGER for g in graphed.sim._graphs.values()), "both must replay as captured graphs"


def test_a_reset_clears_only_its_worlds():
    warp = _env("warp")
    warp.step(0.5 * torch.randn(2, 12, generator=torch.Generator().manual_seed(4)).to(warp.device))
    assert (warp.sim.applied_torque.abs().sum(dim=1) > 0).all()
    kept = warp.sim.applied_torque[1].clone()
    warp.sim.reset(torch.tensor([0], device=warp.device))
    assert warp.sim.applied_torque[0].abs().sum() == 0 and warp.sim.contact_force_max_n[0].abs().sum() == 0
    assert torch.equal(warp.sim.applied_torque[1], kept)
