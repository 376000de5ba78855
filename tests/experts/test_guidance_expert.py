"""The map expert (reasan.experts.guidance) on hand-built guidance fields, and its ground-truth map
(reasan.experts.guidance_map) over a real layout: speeds, slowing near the goal and walls, yaw towards travel,
the look-ahead round a corner, the way back from the inflated band, the bad-value lines."""

import math

import numpy as np
import pytest
import torch

from reasan.errors import ReasanError
from reasan.experts.guidance import GuidanceExpertCfg, carrot, check_cfg, follow_command, path_ahead
from reasan.experts.guidance_map import GuidanceMapCfg, layout_guidance
from reasan.scene.guidance import BatchedGuidance
from reasan.scene.layouts import BOX, ObstacleLayout

CFG = GuidanceExpertCfg()
FAR_M = 10.0


def corridor(length_cells: int = 40, cell_m: float = 0.25) -> BatchedGuidance:
    """A 3-row grid whose middle row is a corridor along +x (y in [0.25, 0.5)), the goal in its last cell."""
    occ = np.ones((3, length_cells), dtype=bool)
    occ[1] = False
    return BatchedGuidance.build(occ, np.array([[1, length_cells - 1]]), cell_m)


def command_in(field: BatchedGuidance, xy, yaw_rad: float, goal_w, clearance_m: float = FAR_M, points: int = 8):
    """The expert's command for one robot at xy with this yaw, given the world goal and clearance."""
    pos, goal = torch.tensor([xy], dtype=torch.float32), torch.tensor([goal_w], dtype=torch.float32)
    path_w = path_ahead(field, torch.zeros(1, dtype=torch.long), pos, goal, points)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    to_b = lambda v: torch.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1]], dim=-1)  # noqa: E731
    return follow_command(to_b(path_w - pos), to_b(goal - pos), torch.tensor([clearance_m]), CFG)[0]


def test_straight_corridor_full_speed_along_it():
    field = corridor()
    cmd = command_in(field, (1.125, 0.375), 0.0, (9.875, 0.375))
    assert torch.allclose(cmd, torch.tensor([CFG.max_speed_m_s, 0.0, 0.0]), atol=1e-5)


def test_near_the_goal_slower():
    field = corridor()
    goal = (9.875, 0.375)
    cmd = command_in(field, (9.875 - 0.5, 0.375), 0.0, goal)
    assert cmd[0].item() == pytest.approx(CFG.goal_speed_gain_1_s * 0.5, abs=1e-5)  # 0.5 m/s < 1.5 m/s
    assert cmd[1].abs().item() < 1e-5


@pytest.mark.parametrize("goal_m, speed_m_s", [(0.5, 0.15), (1.5, 0.45), (2.0, 1.2)])
def test_within_the_hold_radius_the_robot_comes_back_slowly(goal_m, speed_m_s):
    """hold_radius_m 1.5, gain 0.3 inside and 1.5 beyond: speed 0.3 d inside, 0.45 + 1.5 (d - 1.5) beyond."""
    from dataclasses import replace

    cfg = replace(CFG, hold_radius_m=1.5, hold_speed_gain_1_s=0.3, goal_speed_gain_1_s=1.5)
    path = torch.linspace(0.0, goal_m, 8)[None, :, None] * torch.tensor([1.0, 0.0])
    cmd = follow_command(path, torch.tensor([[goal_m, 0.0]]), torch.tensor([FAR_M]), cfg)[0]
    assert cmd[0].item() == pytest.approx(speed_m_s, abs=1e-5) and cmd[1].abs().item() < 1e-6


def test_a_moving_obstacle_coming_at_the_robot_slows_it_one_beside_or_crossing_does_not():
    from dataclasses import replace

    cfg = replace(CFG, yield_range_m=3.0, yield_min_m=1.0, yield_speed_m_s=0.6, yield_corridor_m=1.0)
    path = torch.linspace(0.0, 8.0, 8)[None, :, None] * torch.tensor([1.0, 0.0])
    goal, clear = torch.tensor([[8.0, 0.0]]), torch.tensor([FAR_M])
    speed = lambda moving: follow_command(path, goal, clear, cfg, torch.tensor([moving]))[0, 0].item()  # noqa: E731
    towards = (-1.0, 0.0)
    assert speed([[2.0, 0.3, *towards]]) == pytest.approx(0.6 + (cfg.max_speed_m_s - 0.6) * 0.5, abs=1e-5)  # mid-ramp
    assert speed([[0.8, 0.0, *towards], [2.5, 0.0, *towards]]) == pytest.approx(0.6, abs=1e-5)  # the nearest sets it
    assert speed([[2.0, 1.5, *towards]]) == pytest.approx(cfg.max_speed_m_s, abs=1e-5)  # beside the corridor
    assert speed([[-1.0, 0.0, 1.0, 0.0]]) == pytest.approx(cfg.max_speed_m_s, abs=1e-5)  # behind, catching up
    assert speed([[2.0, 0.0, 0.0, 1.0]]) == pytest.approx(cfg.max_speed_m_s, abs=1e-5)  # crossing the way
    assert follow_command(path, goal, clear, CFG, torch.tensor([[[2.0, 0.0, *towards]]]))[0, 0].item() == \
        pytest.approx(CFG.max_speed_m_s, abs=1e-5)  # off by default


def test_close_to_a_wall_slower():
    field = corridor()
    mid = 0.5 * (CFG.slow_clearance_m + CFG.full_speed_clearance_m)
    cmd = command_in(field, (1.125, 0.375), 0.0, (9.875, 0.375), clearance_m=mid)
    assert cmd[0].item() == pytest.approx(0.5 * CFG.max_speed_m_s, abs=1e-5)
    touching = command_in(field, (1.125, 0.375), 0.0, (9.875, 0.375), clearance_m=0.0)
    assert touching[0].item() == pytest.approx(CFG.min_speed_fraction * CFG.max_speed_m_s, abs=1e-5)


def test_yaw_turns_toward_travel_and_forward_speed_waits():
    field = corridor()
    # facing +y while the corridor runs +x: travel is to the robot's right (-y in its frame)
    cmd = command_in(field, (1.125, 0.375), math.pi / 2, (9.875, 0.375))
    # 1.5 m/s x (1 - 0.4 x 0.5) = 1.2 m/s along travel, all of it lateral: scaled to the 1 m/s lateral limit
    expect_speed = min(CFG.max_speed_m_s * (1.0 - (1.0 - CFG.misaligned_speed_fraction) * 0.5), CFG.max_lateral_m_s)
    assert expect_speed == pytest.approx(1.0)
    assert cmd[0].abs().item() < 1e-5
    assert cmd[1].item() == pytest.approx(-expect_speed, abs=1e-5)
    assert cmd[2].item() == pytest.approx(-min(CFG.yaw_gain * math.pi / 2, CFG.max_yaw_rate_rad_s), abs=1e-5)
    # straight behind: backs off slowly (within the backward limit) and turns at the cap
    back = command_in(field, (1.125, 0.375), math.pi - 1e-3, (9.875, 0.375))
    assert -CFG.max_backward_m_s - 1e-6 <= back[0].item() < 0.0 and abs(back[2].item()) == pytest.approx(CFG.max_yaw_rate_rad_s)


def test_look_ahead_rounds_a_corner():
    # an L: +x for 1 m, then +y; the robot at the start; look-ahead 1.5 m lies 0.5 m up the second leg
    path = torch.tensor([[[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [1.0, 0.5], [1.0, 1.0], [1.0, 1.5]]])
    assert torch.allclose(carrot(path, 1.5), torch.tensor([[1.0, 0.5]]), atol=1e-6)
    # the robot 0.2 m past the first point projects onto the first segment: the carrot moves with it
    assert torch.allclose(carrot(path - torch.tensor([0.2, 0.1]), 1.5), torch.tensor([[0.8, 0.6]]), atol=1e-6)
    # a path shorter than the look-ahead ends at its last point (the goal)
    assert torch.allclose(carrot(path, 10.0), torch.tensor([[1.0, 1.5]]))


def test_a_corner_ahead_slows_the_robot():
    """A right-angle turn just past the carrot caps the speed at corner_speed_m_s; half of one, halfway."""
    far_goal, clear = torch.tensor([[20.0, 0.0]]), torch.tensor([FAR_M])
    leg = torch.linspace(0.0, 1.0, 5)
    up = torch.stack([torch.ones(8), torch.linspace(0.25, 4.0, 8)], dim=1)  # +x for 1 m, then +y
    corner = torch.cat([torch.stack([leg, torch.zeros(5)], dim=1), up])[None]
    cmd = follow_command(corner, far_goal, clear, CFG)[0]
    assert cmd[:2].norm().item() == pytest.approx(CFG.corner_speed_m_s, abs=1e-4)
    straight = torch.stack([torch.linspace(0.0, 8.0, 13), torch.zeros(13)], dim=1)[None]
    assert follow_command(straight, far_goal, clear, CFG)[0, 0].item() == pytest.approx(CFG.max_speed_m_s, abs=1e-5)
    bend = torch.tensor([[1.0, 0.0]]) + torch.linspace(0.25, 4.0, 8)[:, None] * math.sqrt(0.5)  # then 45 degrees
    diagonal = torch.cat([torch.stack([leg, torch.zeros(5)], dim=1), bend])[None]
    half = 0.5 * (CFG.corner_speed_m_s + CFG.max_speed_m_s)
    assert follow_command(diagonal, far_goal, clear, CFG)[0, :2].norm().item() == pytest.approx(half, abs=0.05)


def test_path_ends_at_the_goal_and_falls_back_to_it_without_guidance():
    field = corridor(length_cells=6)
    goal = torch.tensor([[1.4, 0.4]])
    path = path_ahead(field, torch.tensor([0]), torch.tensor([[0.6, 0.4]]), goal, 8)
    assert torch.allclose(path[0, :3, 0], torch.tensor([0.625, 0.875, 1.125]))
    assert torch.allclose(path[0, 5:], goal.expand(3, 2))  # the goal cell is the goal itself, and it stays
    for outside in ([[-3.0, 0.4]], [[0.6, 0.1]]):  # off the grid; in a blocked cell
        path = path_ahead(field, torch.tensor([0]), torch.tensor(outside), goal, 4)
        assert torch.allclose(path, goal.expand(1, 4, 2))


def wall_with_gap() -> ObstacleLayout:
    """Two boxes forming a wall along y = 2 with a 2 m gap at x in [3, 5]; the robot spawns at the origin."""
    lay = ObstacleLayout.empty(1, 2)
    lay.kind[:] = BOX
    lay.center_xy_m[0] = torch.tensor([[0.0, 2.0], [8.0, 2.0]])
    lay.half_extent_m[0] = torch.tensor([[3.0, 0.1], [3.0, 0.1]])
    lay.height_m[:] = 1.0
    return lay


def test_ground_truth_map_goes_through_the_gap_and_back_from_the_band():
    field = layout_guidance(wall_with_gap(), torch.tensor([[[4.0, 4.0]]]), GuidanceMapCfg())
    path = path_ahead(field, torch.tensor([0]), torch.zeros(1, 2), torch.tensor([[4.0, 4.0]]), 40)[0]
    crossing = path[(path[:, 1] > 1.5) & (path[:, 1] < 2.5)]
    assert len(crossing) and bool(((crossing[:, 0] > 3.5) & (crossing[:, 0] < 4.5)).all())  # 0.5 m off the posts
    # 0.3 m below the wall (inside the 0.5 m band) the field still leads somewhere: away from the wall first
    band = path_ahead(field, torch.tensor([0]), torch.tensor([[1.0, 1.6]]), torch.tensor([[4.0, 4.0]]), 4)[0]
    assert bool((band[1:] != torch.tensor([4.0, 4.0])).any(dim=-1).all()) and band[-1, 1] < 1.6


@pytest.mark.parametrize("field_name, value", [("max_speed_m_s", 0.0), ("full_speed_clearance_m", 0.1),
                                              ("min_speed_fraction", 1.5), ("yaw_gain", -1.0)])
def test_bad_values_are_one_line_errors(field_name, value):
    with pytest.raises(ReasanError, match=field_name) as err:
        check_cfg(GuidanceExpertCfg(**{field_name: value}))
    assert "\n" not in str(err.value)
