"""Top-down scene pictures: obstacles, robot and rays land where they are in the world."""

import numpy as np
import pytest
import torch

from reasan.errors import ReasanError
from reasan.eval.scenes import make_scene
from reasan.eval.topdown import COLORS, View, render_scene
from reasan.scene.layouts import ObstacleLayout


def test_obstacle_robot_and_ray_pixels():
    layout = ObstacleLayout.from_numpy(np.array([[1]]), np.array([[[2.0, 0.0]]]), np.array([[[0.3, 0.3]]]),
                                       np.zeros((1, 1)), np.ones((1, 1)), np.zeros((1, 1), bool))
    view = View((0.0, 0.0), 8.0, 200)
    img = render_scene(layout, view, robot_xy=(0.0, 0.0), robot_yaw_rad=0.0)
    px = lambda x, y: tuple(img[tuple(view.to_px(np.array([x, y])).astype(int))])  # noqa: E731
    assert px(2.0, 0.0) == COLORS["static"]
    assert px(0.0, 0.0) == COLORS["robot"]
    assert px(1.0, 0.0) == COLORS["ray"], "the forward ray runs up to the box"
    assert px(-3.5, -3.5) == COLORS["floor"]


def test_every_scene_builds_and_unknown_is_an_error():
    scene = make_scene("hold", seed=1)
    assert scene.layout.num_worlds == 1 and bool((scene.layout.kind >= 0).any())
    with pytest.raises(ReasanError, match="valid scenes"):
        make_scene("nope")
    assert torch.is_tensor(scene.layout.kind)


def test_scene_parameters_come_from_cfg_and_are_checked():
    dense = make_scene("scadense", seed=0)
    sparse = make_scene("scasparse", seed=0)
    assert int((dense.layout.kind >= 0).sum()) > int((sparse.layout.kind >= 0).sum())
    wider = make_scene("scadense", seed=0, overrides={"min_spacing_m": 3.0})
    assert int((wider.layout.kind >= 0).sum()) < int((dense.layout.kind >= 0).sum())
    with pytest.raises(ReasanError, match="unknown parameter"):
        make_scene("maze", overrides={"rowz": 3})
    maze = make_scene("maze", seed=0, overrides={"rows": 8, "cols": 8})
    assert maze.guidance is not None and maze.goal_xy is not None


def test_a_mistyped_scene_file_key_is_one_line_in_scenario_runs_too(monkeypatch, tmp_path):
    import reasan.eval.scenes as scenes
    from reasan.eval.scene_batch import scene_batch
    from reasan.eval.systems import ScenarioCfg

    (tmp_path / "scasparse.toml").write_text((scenes.SCENE_CFG_DIR / "scasparse.toml").read_text()
                                             .replace("[params]", "[params]\nspacing_mm = 3"))
    monkeypatch.setattr(scenes, "SCENE_CFG_DIR", tmp_path)
    with pytest.raises(ReasanError, match=r"unknown parameter\(s\) spacing_mm in .*scasparse.toml; valid: "):
        scene_batch(ScenarioCfg(scenario="scasparse", episodes=2), seed=0)
