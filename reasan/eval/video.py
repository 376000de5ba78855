"""Offscreen MuJoCo rendering of world 0 of a CPU env into an mp4 (headless: reasan sets MUJOCO_GL=egl)."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import imageio.v2 as imageio
import mujoco

from reasan.eval.annotate import caption as draw_caption


class VideoRecorder:
    """Call ``capture(env)`` once per policy step; every ``stride``-th step becomes a frame; ``close()`` writes.
    ``caption(env)`` gives the text lines written on each frame (after its time), e.g. the command being played.

    Shadows and reflections are off: on a machine without a GPU they are software-rendered and cost 4x."""

    def __init__(self, path: Path, policy_hz: float, stride: int = 2, width: int = 480, height: int = 360,
                 camera: str = "track", caption: Callable[[object], list[str]] | None = None):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = imageio.get_writer(str(self.path), fps=policy_hz / stride, macro_block_size=1)
        self._size = (height, width)
        self._camera = camera
        self._stride = stride
        self._step = 0
        self._renderer = None
        self._policy_hz = policy_hz
        self._caption = caption

    def capture(self, env) -> None:
        self._step += 1
        if (self._step - 1) % self._stride:
            return
        model, data = env.sim.world_model_data(0)
        if self._renderer is None:
            self._renderer = mujoco.Renderer(model, *self._size)
        self._renderer.update_scene(data, camera=self._camera)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        frame = self._renderer.render()
        if self._caption is not None:
            lines = self._caption(env)
            frame = draw_caption(frame, [f"t = {(self._step - 1) / self._policy_hz:5.2f} s   {lines[0]}", *lines[1:]])
        self._writer.append_data(frame)

    def close(self) -> None:
        self._writer.close()
        if self._renderer is not None:
            self._renderer.close()
