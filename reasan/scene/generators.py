"""Scene generators by the name a scene file gives (reasan/cfg/scenes/*.toml)."""

from __future__ import annotations

from reasan.scene import eval_scenes, layouts

GENERATORS = {
    "softchase_static": layouts.softchase_static, "scatter": layouts.scatter, "maze_layout": layouts.maze_layout,
    "scasparse": eval_scenes.scasparse, "scadense": eval_scenes.scadense, "dymaze": eval_scenes.dymaze,
    "hold": eval_scenes.hold,
}


def generator(name: str):
    """The generator a scene file names; a ValueError lists the valid names."""
    if name not in GENERATORS:
        raise ValueError(f"unknown scene generator {name!r}; valid: {', '.join(GENERATORS)}")
    return GENERATORS[name]
