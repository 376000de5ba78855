"""Locomotion on terrain: the loco task (same observations, actions and rewards) on a height field of tiles.

All worlds share one MjModel, so they share one terrain (reasan.scene.terrain): the loco curriculum's levels
are its difficulty rows, as in IsaacLab and the release. At every reset a robot spawns at the centre of a
random tile of its level's row, at the ground height there plus the usual 0.40 m; robots that walked far go
one row up (beyond the top: a random row), those that walked little or fell go one row down.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from reasan.scene.terrain import TerrainCfg, check_terrain_cfg, go2_model_with_terrain
from reasan.sim import make_sim
from reasan.tasks.loco import LocoEnv, go2_pd_joints
from reasan.tasks.loco_cfg import LocoEnvCfg


@dataclass
class LocoRoughEnvCfg(LocoEnvCfg):
    terrain: TerrainCfg = field(default_factory=TerrainCfg)
    terrain_curriculum: bool = True
    """False: levels are spread evenly over the rows by env index and held (evaluation on every difficulty)."""
    demote_on_fall: bool = True
    """A fallen robot goes one row down even if it walked far (the flat task demotes by distance only)."""


def spread_levels(env_ids: torch.Tensor, num_envs: int, num_levels: int) -> torch.Tensor:
    """Level of each env (k,) when N envs are spread evenly over the levels: env i sits at the middle of its share,
    so one env is on the middle level and N = num_levels envs take one level each."""
    return ((2 * env_ids + 1) * num_levels) // (2 * num_envs)


class LocoRoughEnv(LocoEnv):
    """LocoEnv on cfg.terrain; ``field`` is the generated terrain (reasan.scene.terrain.TerrainField)."""

    def __init__(self, cfg: LocoRoughEnvCfg):
        check_terrain_cfg(cfg.terrain, "env.terrain")
        model, self.field = go2_model_with_terrain(cfg.terrain)
        sim = make_sim(model, cfg.num_envs, go2_pd_joints(model), backend=cfg.backend, device=cfg.sim_device,
                       num_threads=cfg.num_threads)
        dev = sim.device
        self._tile_xy_m = torch.tensor(self.field.tile_centers_xy_m, dtype=torch.float32, device=dev)
        self._tile_ground_m = torch.tensor(self.field.spawn_height_m, dtype=torch.float32, device=dev)
        self._row_difficulty = torch.tensor(self.field.difficulty, dtype=torch.float32, device=dev)
        self._died = torch.zeros(cfg.num_envs, dtype=torch.bool, device=dev)  # before the first step: nobody fell
        super().__init__(cfg, sim)

    def terrain_rows(self, levels: torch.Tensor) -> torch.Tensor:
        """Difficulty row of each curriculum level in levels (k,)."""
        return levels * self.cfg.terrain.num_rows // self.cfg.curriculum.num_levels

    def _spawn_ground(self, env_ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        rows = self.terrain_rows(self.levels[env_ids])
        cols = torch.randint(0, self.cfg.terrain.num_cols, rows.shape, generator=self.generator, device=self.device)
        return self._tile_xy_m[rows, cols], self._tile_ground_m[rows, cols]

    def _demoted(self, env_ids: torch.Tensor, walked_m: torch.Tensor) -> torch.Tensor:
        down = super()._demoted(env_ids, walked_m)
        fell = self._died[env_ids]
        self._died.index_fill_(0, env_ids, False)  # a fall counts at the reset it caused, not at a later one
        return down | fell if self.cfg.demote_on_fall else down

    def _update_levels(self, env_ids: torch.Tensor) -> dict[str, float | torch.Tensor]:
        if self.cfg.terrain_curriculum:
            log = super()._update_levels(env_ids)
        else:
            self.levels[env_ids] = spread_levels(env_ids, self.num_envs, self.cfg.curriculum.num_levels)
            log = {"/curriculum/mean_level": self.levels.float().mean()}
        log["/curriculum/terrain_difficulty"] = self._row_difficulty[self.terrain_rows(self.levels)].mean()
        return log

    def state_dict(self) -> dict:
        return super().state_dict() | {"terrain_kind": self.cfg.terrain.kind}

    def load_state_dict(self, state: dict) -> None:
        """A checkpoint of another ground (a flat loco run being fine-tuned here) keeps its gait switch and command
        ranges, but its levels measured walking on that ground: the terrain curriculum starts at the easiest row."""
        super().load_state_dict(state)
        if state.get("terrain_kind") != self.cfg.terrain.kind:
            self.levels.zero_()
