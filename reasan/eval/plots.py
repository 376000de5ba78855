"""Pictures of one scenario episode (world 0 of a run, reasan.eval.scenarios.Trace), raster only (numpy + Pillow):

- left: top-down view (reasan.eval.topdown) at the moment of the smallest clearance: obstacles there, the path
  walked, the goal, the 180 rays the policies saw, and the velocity commands before (blue) and after (red) the
  shield as arrows (1 m per m/s), also every second along the path;
- right: the command before and after the shield over time (v_x, v_y, w_z), and the nearest ray / clearance.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from reasan.eval.topdown import View, render_scene

BEFORE, AFTER = (40, 90, 220), (220, 50, 40)
PATH, RAY, HIT, GRID, TEXT = (60, 60, 60), (120, 170, 235), (200, 40, 40), (215, 215, 215), (20, 20, 20)
ROBOT = (20, 120, 60)


def snapshot_index(trace) -> int:
    """The step with the smallest clearance while the world still counted (the last step if none)."""
    a = trace.arrays()
    clear = np.where(a["active"], a["clearance"], np.inf)
    return int(np.argmin(clear)) if np.isfinite(clear).any() else len(clear) - 1


def counted_steps(a: dict) -> int:
    """Index of the last trace row while the world still counted."""
    on = np.nonzero(a["active"])[0]
    return int(on[-1]) if on.size else 0


def _view(a: dict, size_px: int) -> View:
    pts = np.concatenate([a["xy"], a["goal"]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    side = float(np.clip((hi - lo).max() + 5.0, 8.0, 45.0))
    return View(tuple(float(c) for c in (lo + hi) / 2), side, size_px)


def _arrow(draw: ImageDraw.ImageDraw, view: View, start: np.ndarray, vec: np.ndarray, color, width: int = 3) -> None:
    if np.linalg.norm(vec) < 1e-3:
        return
    a, b = view.to_px(start), view.to_px(start + vec)
    draw.line([(a[1], a[0]), (b[1], b[0])], fill=color, width=width)
    ang = math.atan2(b[0] - a[0], b[1] - a[1])
    head = 4 + 2 * width
    for side in (-0.5, 0.5):
        draw.line([(b[1], b[0]), (b[1] - head * math.cos(ang + side), b[0] - head * math.sin(ang + side))],
                  fill=color, width=width)


def _world(vec_b: np.ndarray, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * vec_b[0] - s * vec_b[1], s * vec_b[0] + c * vec_b[1]])


def topdown(trace, k: int | None = None, size_px: int = 600) -> np.ndarray:
    """RGB (size_px, size_px, 3): the top-down view at step k (default: snapshot_index)."""
    a = trace.arrays()
    k = snapshot_index(trace) if k is None else k
    layout = trace.layout.select([0])
    slots = np.arange(trace.num_static, layout.max_obstacles)
    if slots.size:
        import torch

        layout.center_xy_m[0, slots] = torch.as_tensor(a["moving_xy"][k], dtype=torch.float32)
        layout.yaw_rad[0, slots] = torch.as_tensor(a["moving_yaw"][k], dtype=torch.float32)
    view = _view(a, size_px)
    xy, yaw = a["xy"][k], float(a["yaw"][k])
    img = Image.fromarray(render_scene(layout, view, xy.tolist(), yaw, a["goal"][k], rays=False,
                                       mesh=getattr(trace, "mesh", None)))
    draw = ImageDraw.Draw(img)
    rays = a["rays"][k] * 3.0
    angles = yaw - math.pi + np.arange(rays.size) * (2 * math.pi / rays.size)
    for d, ang in zip(np.clip(rays, 0.0, 3.0), angles):
        end = xy + d * np.array([math.cos(ang), math.sin(ang)])
        p, q = view.to_px(xy), view.to_px(end)
        draw.line([(p[1], p[0]), (q[1], q[0])], fill=RAY, width=1)
        if d < 2.95:
            draw.ellipse([q[1] - 2, q[0] - 2, q[1] + 2, q[0] + 2], fill=HIT)
    path = [tuple(view.to_px(p)[::-1]) for p in a["xy"][: counted_steps(a) + 1]]
    if len(path) > 1:
        draw.line(path, fill=PATH, width=2)
    centre, radius = view.to_px(xy), 0.2 * size_px / view.side_m
    draw.ellipse([centre[1] - radius, centre[0] - radius, centre[1] + radius, centre[0] + radius], fill=ROBOT)
    nose = view.to_px(xy + 0.4 * np.array([math.cos(yaw), math.sin(yaw)]))
    draw.line([(centre[1], centre[0]), (nose[1], nose[0])], fill=ROBOT, width=3)
    every = max(int(round(1.0 / max(a["t"][1] - a["t"][0], 1e-6))) if len(a["t"]) > 1 else 1, 1)
    for i in range(0, len(a["t"]), every):
        if a["active"][i]:
            _arrow(draw, view, a["xy"][i], 0.5 * _world(a["command"][i][:2], a["yaw"][i]), BEFORE, 1)
            _arrow(draw, view, a["xy"][i], 0.5 * _world(a["output"][i][:2], a["yaw"][i]), AFTER, 1)
    _arrow(draw, view, xy, _world(a["command"][k][:2], yaw), BEFORE, 3)
    _arrow(draw, view, xy, _world(a["output"][k][:2], yaw), AFTER, 3)
    draw.text((8, 6), f"{trace.scenario} / {trace.system}: {trace.outcome}, t = {a['t'][k]:.2f} s, "
                      f"clearance {a['clearance'][k]:.2f} m", fill=TEXT)
    draw.text((8, 20), "blue: input command   red: after the shield   (1 m per m/s)", fill=TEXT)
    draw.text((8, size_px - 16), f"{view.side_m:.0f} m across", fill=TEXT)
    return np.asarray(img)


def _panel(draw: ImageDraw.ImageDraw, box, t: np.ndarray, series: list[tuple[np.ndarray, tuple]], label: str,
           t_mark: float | None, t_max: float) -> None:
    x0, y0, x1, y1 = box
    draw.rectangle(box, outline=GRID)
    values = np.concatenate([s for s, _ in series]) if series else np.zeros(1)
    values = values[np.isfinite(values)]
    lo, hi = (float(values.min()), float(values.max())) if values.size else (-1.0, 1.0)
    if hi - lo < 0.2:
        lo, hi = lo - 0.1, hi + 0.1
    pad = 0.08 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    fx = lambda v: x0 + (x1 - x0) * v / max(t_max, 1e-6)  # noqa: E731
    fy = lambda v: y1 - (y1 - y0) * (v - lo) / (hi - lo)  # noqa: E731
    if lo < 0 < hi:
        draw.line([(x0, fy(0.0)), (x1, fy(0.0))], fill=GRID)
    step = 5.0 if t_max > 12 else 1.0
    for tick in np.arange(0.0, t_max + 1e-6, step):
        draw.line([(fx(tick), y1), (fx(tick), y1 - 4)], fill=TEXT)
        draw.text((fx(tick) - 6, y1 + 2), f"{tick:g}", fill=TEXT)
    if t_mark is not None:
        draw.line([(fx(t_mark), y0), (fx(t_mark), y1)], fill=(150, 150, 150))
    for values, color in series:
        pts = [(fx(a), fy(b)) for a, b in zip(t, values) if np.isfinite(b)]
        if len(pts) > 1:
            draw.line(pts, fill=color, width=2)
    draw.text((x0 + 4, y0 + 2), label, fill=TEXT)
    draw.text((x1 - 40, y0 + 2), f"{hi:+.1f}", fill=TEXT)
    draw.text((x1 - 40, y1 - 14), f"{lo:+.1f}", fill=TEXT)


def command_plot(trace, k: int | None = None, width: int = 600, height: int = 600) -> np.ndarray:
    """RGB (height, width, 3): v_x, v_y, w_z before (blue) and after (red) the shield over time, and the nearest
    ray (blue) / clearance (gray), m; the gray vertical line marks the top-down view's moment."""
    a = trace.arrays()
    k = snapshot_index(trace) if k is None else k
    t = a["t"][: max(counted_steps(a) + 1, 2)]
    img = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    draw.text((10, 6), "velocity command before (blue) and after (red) the shield", fill=TEXT)
    rows, top, gap = 4, 26, 22
    h = (height - top - rows * gap) / rows
    t_max = float(t[-1]) if t.size else 1.0
    labels = ("v_x m/s", "v_y m/s", "w_z rad/s")
    for i in range(3):
        box = (46, top + i * (h + gap), width - 10, top + i * (h + gap) + h)
        _panel(draw, box, t, [(a["command"][: t.size, i], BEFORE), (a["output"][: t.size, i], AFTER)], labels[i],
               a["t"][k] if k < len(a["t"]) else None, t_max)
    box = (46, top + 3 * (h + gap), width - 10, top + 3 * (h + gap) + h)
    nearest = a["rays"][: t.size].min(axis=1) * 3.0
    clearance = np.clip(a["clearance"][: t.size], 0.0, 6.0)
    _panel(draw, box, t, [(clearance, (120, 120, 120)), (nearest, BEFORE)], "nearest ray (blue) / clearance m",
           a["t"][k] if k < len(a["t"]) else None, t_max)
    draw.text((width // 2 - 20, height - 14), "time s", fill=TEXT)
    return np.asarray(img)


def episode_figure(trace, size_px: int = 600) -> np.ndarray:
    """The top-down view and the command plot side by side (size_px x 2 size_px RGB)."""
    k = snapshot_index(trace)
    return np.concatenate([topdown(trace, k, size_px), command_plot(trace, k, size_px, size_px)], axis=1)


def write_png(path: Path, image: np.ndarray) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(path)
    return path
