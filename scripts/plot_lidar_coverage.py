"""Draw docs/lidar-coverage.png: which cells of the 30 x 180 LiDAR grid the synthetic Mid-360 pattern
hits in 1, 5 and 25 frames (6 000 rays each), and print the coverage numbers quoted in
docs/lidar-pattern.md.

    /work/venv/bin/python scripts/plot_lidar_coverage.py [--out docs/lidar-coverage.png] [--scale 4]

Only numpy + imageio (no matplotlib). Each panel is the grid seen from the sensor (far field: the
rays' own azimuth/elevation), elevation up, azimuth -180 deg at the left; white = hit, black = not hit
inside the field (elevation -5..52 deg), dark red = outside the field (the top row, 53..55 deg).
Ticks below each panel mark azimuth -180, -90, 0, 90, 180 deg; ticks left of it mark elevation 0 deg.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import torch

from reasan.raycast.lidar_grid import GRID_SHAPE, MAX_RANGE_M, bin_fov_rows, bin_points
from reasan.raycast.lidar_pattern import (
    ELEVATION_RANGE_DEG,
    RAYS_PER_FRAME,
    cached_pattern,
    directions_sensor_frame,
    pattern_frame,
)

WINDOWS = (1, 5, 25)
FOV_ROWS = bin_fov_rows((-5.0, ELEVATION_RANGE_DEG[1]))

# 3 x 5 bitmap font for the panel captions.
_FONT = {
    "0": "111101101101111", "1": "010110010010111", "2": "111001111100111", "3": "111001111001111",
    "4": "101101111001001", "5": "111100111001111", "6": "111100111101111", "7": "111001001001001",
    "8": "111101111101111", "9": "111101111001111", ".": "000000000000010", "%": "101001010100101",
    " ": "000000000000000", "F": "111100110100100", "R": "110101110101101", "A": "010101111101101",
    "M": "101111111101101", "E": "111100110100111", "S": "111100111001111",
}


def frame_hits(num_frames: int) -> np.ndarray:
    """(num_frames, 30, 180) bool: cells hit by each single frame of the default table."""
    table = cached_pattern()
    dirs = np.stack([directions_sensor_frame(pattern_frame(table, k)) for k in range(num_frames)])
    grid = bin_points(torch.from_numpy(dirs), torch.ones(dirs.shape[:2], dtype=torch.bool))
    return (grid < MAX_RANGE_M).numpy()


def coverage(hit: np.ndarray) -> float:
    """Fraction of in-field cells (rows 0..28) that are hit."""
    return float(hit[..., FOV_ROWS.start:FOV_ROWS.stop, :].mean(axis=(-2, -1)))


def draw_text(img: np.ndarray, text: str, x: int, y: int, px: int, color=(255, 255, 255)) -> None:
    for ch in text.upper():
        bits = _FONT[ch]
        for i, b in enumerate(bits):
            if b == "1":
                r, c = divmod(i, 3)
                img[y + r * px:y + (r + 1) * px, x + c * px:x + (c + 1) * px] = color
        x += 4 * px


def panel(hit: np.ndarray, scale: int) -> np.ndarray:
    """RGB image of one (30, 180) hit mask, row 0 (lowest elevation) at the bottom."""
    rgb = np.zeros((*GRID_SHAPE, 3), dtype=np.uint8)
    outside = np.ones(GRID_SHAPE[0], dtype=bool)
    outside[FOV_ROWS.start:FOV_ROWS.stop] = False
    rgb[outside] = (90, 25, 25)
    rgb[hit] = (255, 255, 255)
    rgb = rgb[::-1]
    return np.repeat(np.repeat(rgb, scale, axis=0), scale, axis=1)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "lidar-coverage.png")
    parser.add_argument("--scale", type=int, default=4, help="pixels per grid cell")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)

    table = cached_pattern()
    num_frames = len(table) // RAYS_PER_FRAME  # 100 frames in the 600 000-sample table
    per_frame = frame_hits(num_frames)

    print(f"table: {len(table)} samples = {num_frames} frames of {RAYS_PER_FRAME} rays; "
          f"in-field cells: rows {FOV_ROWS.start}..{FOV_ROWS.stop - 1} x 180 = {len(FOV_ROWS) * 180}")
    from_zero = {}
    for w in WINDOWS:
        windows = np.stack([np.logical_or.reduce(per_frame[np.arange(s, s + w) % num_frames]) for s in range(num_frames)])
        covs = np.array([coverage(h) for h in windows])
        from_zero[w] = windows[0]
        print(f"{w:>2} frame(s) ({w * 20:>3} ms, {w * RAYS_PER_FRAME:>6} rays): from frame 0 {covs[0]:.4f}; "
              f"over all {num_frames} start frames mean {covs.mean():.4f}, min {covs.min():.4f}, max {covs.max():.4f}")

    s = args.scale
    px = max(1, s // 2 + 1)
    caption_h = 5 * px + 2 * s
    gap, margin = 6 * s, 2 * s
    panels = [panel(from_zero[w], s) for w in WINDOWS]
    ph, pw = panels[0].shape[:2]
    width = margin * 2 + len(panels) * pw + (len(panels) - 1) * gap
    height = margin * 2 + caption_h + ph
    img = np.full((height, width, 3), (120, 120, 120), dtype=np.uint8)
    for i, (w, p) in enumerate(zip(WINDOWS, panels)):
        x = margin + i * (pw + gap)
        top = margin + caption_h
        img[top:top + ph, x:x + pw] = p
        for az_deg in (-180, -90, 0, 90, 180):  # azimuth ticks under the panel
            cx = min(x + round((az_deg + 180) / 2 * s), x + pw - 1)
            img[top + ph:top + ph + margin // 2 + 1, max(cx - 1, x):cx + 1] = (255, 200, 0)
        horizon_y = top + ph - round((0.0 + 5.0) / 2 * s)  # elevation 0 deg
        img[horizon_y - 1:horizon_y + 1, x - margin:x - 1] = (255, 200, 0)
        label = f"{w} FRAME{'S' if w > 1 else ''} {100 * coverage(from_zero[w]):.1f}%"
        draw_text(img, label, x, margin, px)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    imageio.imwrite(args.out, img)
    print(f"wrote {args.out} ({width} x {height})")


if __name__ == "__main__":
    main()
