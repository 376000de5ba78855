"""Pictures read without the code: scene views have a legend, a scale bar, markers that stay visible and guidance
arrows with heads; walk videos carry the command being played."""

from __future__ import annotations

import numpy as np
import pytest

from reasan.eval import captions
from reasan.eval.annotate import PANEL, scale_bar_m
from reasan.eval.scenes import make_scene, render
from reasan.eval.topdown import COLORS, MARKER_MIN_PX, View, render_scene
from reasan.scene.guidance import GuidanceField
from reasan.scene.layouts import ObstacleLayout


@pytest.mark.parametrize("side_m, bar_m", [(8.0, 1.0), (12.0, 2.0), (30.0, 5.0), (70.0, 10.0), (3.0, 0.5)])
def test_scale_bar_is_a_round_fifth_of_the_view(side_m, bar_m):
    assert scale_bar_m(side_m) == bar_m


def test_maze_view_keeps_robot_and_goal_visible_and_has_legend_and_scale():
    img = render("maze", seed=0)
    scene = make_scene("maze", seed=0)
    view = View((0.0, 0.0), scene.view_side_m, img.shape[0])
    for xy, color in ((scene.spawn_xy, COLORS["robot"]), (scene.goal_xy, COLORS["goal"])):
        r, c = view.to_px(np.asarray(xy)).astype(int)
        assert tuple(img[r, c + MARKER_MIN_PX - 2]) == color, f"{color} marker is smaller than {MARKER_MIN_PX} px"
    assert (img[10:40, 10:60] == PANEL).all(axis=-1).mean() > 0.5, "no legend panel top left"
    bottom = img[-30:, :150]
    assert (bottom == PANEL).all(axis=-1).mean() > 0.3, "no scale bar panel bottom left"


def test_guidance_arrows_have_heads():
    field = GuidanceField(np.zeros((1, 2), bool), 2.0, (-2.0, -1.0), (0, 1))  # the left cell points right (+x)
    img = render_scene(ObstacleLayout.empty(1, 1), View((0.0, 0.0), 4.0, 200), rays=False, robot_xy=(5.0, 5.0),
                       guidance=field)
    guide = np.argwhere((img == COLORS["guide"]).all(axis=-1))
    rows_at_tip = guide[guide[:, 1] > guide[:, 1].max() - 10][:, 0]
    rows_at_tail = guide[guide[:, 1] < guide[:, 1].min() + 10][:, 0]
    assert np.ptp(rows_at_tip) >= 6 and np.ptp(rows_at_tail) <= 2, "the arrow's barbs spread only at its tip"


def test_walk_video_frames_carry_the_command(exported, tmp_path):
    import imageio.v2 as imageio

    from reasan.eval.video import VideoRecorder
    from reasan.eval.walk import Segment, run_tour
    from reasan.policies.runners import TorchOnnxPolicy

    path = tmp_path / "walk.mp4"
    recorder = VideoRecorder(path, policy_hz=50.0, caption=captions.walk)
    lines = []
    run_tour(TorchOnnxPolicy(exported / "policy.onnx", batch=1), segments=(Segment("f", (0.8, 0.0, 0.3), 0.4),),
             frame_callback=lambda env: (recorder.capture(env), lines.append(captions.walk(env))))
    recorder.close()
    assert lines[-1][0] == "command   v_x +0.80 m/s  v_y +0.00 m/s  w_z +0.30 rad/s"
    assert lines[-1][1].startswith("measured  v_x ")
    frame = np.asarray(imageio.get_reader(path).get_data(0))
    band = frame[:30].reshape(-1, 3).astype(int)
    dark = (band.sum(axis=1) < 200).mean()
    assert (band.sum(axis=1) > 700).mean() > 0.6 and dark > 0.01, "no caption band with text on top of the frame"
