"""Line charts of a benchmark figure against training time, raster only (numpy + Pillow), e.g. SoftChase success
against CPU minutes for several training recipes (docs/results.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

COLORS = ((40, 90, 220), (220, 50, 40), (30, 150, 70), (150, 60, 180), (230, 140, 20))
AXES, GRID, TEXT = (40, 40, 40), (225, 225, 225), (20, 20, 20)


def line_chart(series: dict[str, list[tuple[float, float]]], x_label: str, y_label: str, title: str,
               y_range: tuple[float, float] = (0.0, 100.0), size_px: tuple[int, int] = (720, 440),
               bar: float | None = None) -> np.ndarray:
    """(H, W, 3) uint8: one polyline with dots per series (label -> [(x, y), ...]); ``bar`` draws a dashed
    horizontal line at that y (a floor to reach)."""
    if not series or not any(series.values()):
        raise ValueError("line_chart needs at least one series with a point")
    w, h = size_px
    left, right, top, bottom = 64, 190, 52, 48
    img = Image.new("RGB", (w, h), (255, 255, 255))
    d = ImageDraw.Draw(img)
    x_max = max(x for pts in series.values() for x, _ in pts) * 1.05 or 1.0
    y0, y1 = y_range
    px = lambda x: left + (w - left - right) * x / x_max  # noqa: E731
    py = lambda y: h - bottom - (h - top - bottom) * (y - y0) / (y1 - y0)  # noqa: E731
    for k in range(6):  # horizontal grid with labels
        y = y0 + (y1 - y0) * k / 5
        d.line([(left, py(y)), (w - right, py(y))], fill=GRID)
        d.text((8, py(y) - 6), f"{y:g}", fill=TEXT)
    for k in range(6):
        x = x_max * k / 5
        d.text((px(x) - 8, h - bottom + 6), f"{x:.0f}", fill=TEXT)
    d.line([(left, top), (left, h - bottom), (w - right, h - bottom)], fill=AXES, width=2)
    if bar is not None:
        for x in range(left, w - right, 12):
            d.line([(x, py(bar)), (min(x + 6, w - right), py(bar))], fill=(120, 120, 120), width=1)
        d.text((left + 6, py(bar) - 14), f"floor {bar:g}", fill=TEXT)
    for i, (label, pts) in enumerate(series.items()):
        color = COLORS[i % len(COLORS)]
        pts = sorted(pts)
        xy = [(px(x), py(y)) for x, y in pts]
        if len(xy) > 1:
            d.line(xy, fill=color, width=3)
        for x, y in xy:
            d.ellipse([x - 4, y - 4, x + 4, y + 4], fill=color)
        d.rectangle([w - right + 8, top + 20 * i + 4, w - right + 20, top + 20 * i + 16], fill=color)
        d.text((w - right + 26, top + 20 * i + 4), label, fill=TEXT)
    d.text((left, 8), title, fill=TEXT)
    d.text(((w - right + left) // 2 - 40, h - 20), x_label, fill=TEXT)
    d.text((8, top - 20), y_label, fill=TEXT)
    return np.asarray(img)


def write_chart(path: Path, image: np.ndarray) -> Path:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(path)
    return Path(path)
