"""Text on pictures and video frames (Pillow): a legend, a scale bar in metres and caption lines, so a picture
reads without the code that drew it."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from reasan.eval.topdown import View

TEXT, PANEL, OUTLINE = (20, 20, 20), (255, 255, 255), (120, 120, 120)


@lru_cache(maxsize=4)
def font(size: int = 14) -> ImageFont.ImageFont:
    return ImageFont.load_default(size=size)


def scale_bar_m(side_m: float) -> float:
    """A round length (1, 2 or 5 x 10^k m) of about a fifth of the view."""
    target = side_m / 5.0
    base = 10.0 ** math.floor(math.log10(target))
    return max(m * base for m in (1.0, 2.0, 5.0) if m * base <= target)


def _panel(draw: ImageDraw.ImageDraw, box: tuple[float, float, float, float]) -> None:
    draw.rectangle(box, fill=PANEL, outline=OUTLINE)


def legend(img: np.ndarray, view: View, title: str, entries: list[tuple[tuple[int, int, int], str]]) -> np.ndarray:
    """``img`` with a title and colour key (top left) and a scale bar (bottom left)."""
    out = Image.fromarray(img)
    draw = ImageDraw.Draw(out)
    f, line = font(14), 18
    width = max(draw.textlength(t, font=f) for t in [title, *(label for _, label in entries)]) + 34
    _panel(draw, (6, 6, 6 + width, 12 + line * (1 + len(entries))))
    draw.text((12, 9), title, fill=TEXT, font=f)
    for i, (color, label) in enumerate(entries, start=1):
        y = 10 + i * line
        draw.rectangle((12, y + 2, 24, y + 14), fill=color, outline=OUTLINE)
        draw.text((30, y), label, fill=TEXT, font=f)
    bar_m = scale_bar_m(view.side_m)
    bar_px = bar_m * view.size_px / view.side_m
    y = view.size_px - 16
    _panel(draw, (6, y - 22, 20 + max(bar_px, 60), view.size_px - 6))
    draw.line([(12, y), (12 + bar_px, y)], fill=TEXT, width=3)
    for x in (12, 12 + bar_px):
        draw.line([(x, y - 5), (x, y + 5)], fill=TEXT, width=2)
    draw.text((12, y - 20), f"{bar_m:g} m", fill=TEXT, font=f)
    return np.asarray(out)


def caption(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    """``frame`` with ``lines`` of text on a light band along its top."""
    out = Image.fromarray(frame)
    draw = ImageDraw.Draw(out)
    f, line = font(13), 16
    draw.rectangle((0, 0, out.width, 6 + line * len(lines)), fill=PANEL)
    for i, text in enumerate(lines):
        draw.text((6, 3 + i * line), text, fill=TEXT, font=f)
    return np.asarray(out)
