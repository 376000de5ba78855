"""Training-curve charts (reasan.eval.curves)."""

import numpy as np
import pytest

from reasan.eval.curves import COLORS, line_chart, write_chart


def test_chart_draws_each_series_in_its_colour(tmp_path):
    img = line_chart({"a": [(0, 10), (30, 60)], "b": [(10, 0), (20, 90)]}, "CPU minutes", "success %", "t", bar=85)
    assert img.dtype == np.uint8 and img.ndim == 3
    for color in COLORS[:2]:
        assert (img.reshape(-1, 3) == color).all(axis=1).sum() > 50  # lines and dots of both series
    path = write_chart(tmp_path / "c.png", img)
    assert path.is_file() and path.stat().st_size > 1000


def test_chart_needs_a_point():
    with pytest.raises(ValueError, match="at least one series"):
        line_chart({"a": []}, "x", "y", "t")
