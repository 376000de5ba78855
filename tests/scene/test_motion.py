"""Dynamic-obstacle motion: SoftChase crosses the robot and chases it; ping-pong shuttles between its ends."""

import torch

from reasan.scene.motion import MotionCfg, PingPong, SoftChase

DT = 0.02


def test_softchase_first_leg_crosses_the_robot_start():
    gen = torch.Generator().manual_seed(0)
    chase = SoftChase(64, 3, MotionCfg(), gen)
    robot = torch.randn(64, 2)
    chase.reset(torch.arange(64), robot)
    radius = (chase.pos - robot[:, None]).norm(dim=-1)
    assert ((radius >= 3.0) & (radius <= 4.0)).all()
    assert torch.allclose((chase.pos + chase.target) / 2, robot[:, None].expand_as(chase.pos), atol=1e-5)
    before = chase.pos.clone()
    chase.step(robot, DT)
    moved = (chase.pos - before).norm(dim=-1)
    assert torch.allclose(moved, chase.speed * DT, atol=1e-6)
    assert ((chase.speed >= 0.5) & (chase.speed <= 1.2)).all()
    heading = chase.velocity_xy / chase.velocity_xy.norm(dim=-1, keepdim=True)
    to_robot = robot[:, None] - chase.pos
    assert (torch.sum(heading * to_robot, dim=-1) > 0).all(), "first leg heads toward the robot"


def test_softchase_turns_to_aim_past_the_robot():
    gen = torch.Generator().manual_seed(1)
    chase = SoftChase(1, 1, MotionCfg(), gen)
    robot = torch.zeros(1, 2)
    chase.reset(torch.arange(1), robot)
    moved_robot = torch.tensor([[0.5, 1.0]])
    for _ in range(1000):
        old_target = chase.target.clone()
        chase.step(moved_robot, DT)
        if not torch.equal(old_target, chase.target):
            break
    else:
        raise AssertionError("the obstacle never reached its first target")
    leg = chase.target - chase.pos
    assert float(leg.norm()) >= 2.0 - 1e-5
    to_robot = moved_robot - chase.pos
    cos = float((leg * to_robot).sum() / (leg.norm() * to_robot.norm()))
    assert cos > 0.999, "the new leg points through the robot's current position"


def test_pingpong_shuttles_between_its_ends():
    gen = torch.Generator().manual_seed(2)
    motion = PingPong(2, 4, MotionCfg(speed_range_m_s=(1.0, 1.0), mirror_prob=0.0), gen)
    robot = torch.zeros(2, 2)
    motion.reset(torch.arange(2), robot, num_active=torch.tensor([4, 2]))
    a, b = motion.pos.clone(), motion.target.clone()
    assert torch.allclose(a.norm(dim=-1), b.norm(dim=-1), atol=1e-5), "both ends on the same ring"
    visited_b = torch.zeros(2, 4, dtype=torch.bool)
    back_at_a = torch.zeros(2, 4, dtype=torch.bool)
    for _ in range(2000):
        motion.step(DT)
        visited_b |= (motion.pos - b).norm(dim=-1) < 0.5
        back_at_a |= visited_b & ((motion.pos - a).norm(dim=-1) < 0.5)
    assert visited_b.all() and back_at_a.all()
