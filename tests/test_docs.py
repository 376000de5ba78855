"""docs/scenarios.md covers every scenario and scene, and every picture it shows exists (and every picture in
docs/scenes/ is shown)."""

from __future__ import annotations

import re
from pathlib import Path

from reasan.cli.play import NAV_SCENARIOS, SHIELD_SCENARIOS
from reasan.eval.scenes import SCENES

DOCS = Path(__file__).resolve().parents[1] / "docs"
SCENARIOS_MD = DOCS / "scenarios.md"


def _text() -> str:
    return SCENARIOS_MD.read_text(encoding="utf-8")


def _headed_names(text: str) -> set[str]:
    """Every `name` in backticks on a markdown heading line."""
    return {name for line in text.splitlines() if line.startswith("#") for name in re.findall(r"`([^`]+)`", line)}


def _images(text: str) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", text)


def test_every_scenario_and_scene_has_a_section():
    headed = _headed_names(_text())
    names = [*NAV_SCENARIOS, *SHIELD_SCENARIOS, *SCENES]
    missing = [n for n in names if n not in headed]
    assert not missing, f"docs/scenarios.md has no section heading naming {missing}"


def test_every_scene_file_is_named():
    text = _text()
    missing = [n for n in SCENES if f"reasan/cfg/scenes/{n}.toml" not in text
               and not re.search(rf"`{re.escape(n)}\.toml`", text)]
    assert not missing, f"docs/scenarios.md does not say where the scene files of {missing} live"


def test_every_image_exists_and_every_picture_is_shown():
    shown = _images(_text())
    assert shown, "docs/scenarios.md shows no picture"
    missing = [p for p in shown if not (DOCS / p).is_file()]
    assert not missing, f"docs/scenarios.md shows missing images {missing}"
    unshown = sorted(p.name for p in (DOCS / "scenes").glob("*.png")
                     if p.resolve() not in {(DOCS / s).resolve() for s in shown})
    assert not unshown, f"docs/scenes/ holds pictures docs/scenarios.md does not show: {unshown}"
    scene_pictures = [n for n in SCENES if f"scenes/{n}.png" not in shown]
    assert not scene_pictures, f"no picture of the scenes {scene_pictures}"
