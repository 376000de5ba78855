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


GPU_ATTEMPT_WORDING = re.compile(r"could be (had|started)|device-minutes?|nvidia-h[12]00|\btries\b|failed starts?|"
                                 r"start attempts?|this session", re.IGNORECASE)
"""How the documents once spoke of getting a GPU machine: a library's reader needs what trained each model instead."""


def test_the_documents_speak_of_the_library_not_of_getting_machines():
    files = [DOCS.parent / "README.md", *sorted(DOCS.glob("*.md"))]
    found = [f"{p.name}: {m.group(0)!r}" for p in files for m in GPU_ATTEMPT_WORDING.finditer(p.read_text("utf-8"))]
    assert not found, f"wording about getting GPU machines: {found}"


def test_the_training_log_and_the_readme_name_each_shipped_models_hardware():
    log = (DOCS / "training-log.md").read_text("utf-8")
    assert "| 0 |" not in log, "the training log lists a job that trained nothing"
    assert "2-core x86_64" in log
    readme = (DOCS.parent / "README.md").read_text("utf-8")
    table = readme[readme.index("### Shipped models"):readme.index("#### What the verdicts mean")]
    assert "| module | hardware |" in table
    for module in ("loco", "shield", "nav", "estimator", "estimator-main", "estimator-fast"):
        row = re.search(rf"^\| `{re.escape(module)}` \| ([^|]+) \|", table, re.MULTILINE)
        assert row and re.search(r"CPU|GPU|NVIDIA", row.group(1)), f"README's models table gives no hardware for {module}"
