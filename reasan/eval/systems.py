"""Which systems a navigation scenario runs and from which model files, and the scenario's settings."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from reasan.errors import ReasanError
from reasan.paths import MODELS_DIR, resolve_model_path

SCENARIOS = ("scasparse", "scadense", "maze", "dymaze", "hold", "multirobot", "mesh")
EPISODE_S = {"scasparse": 15.0, "scadense": 15.0, "maze": 30.0, "dymaze": 30.0, "hold": 15.0, "multirobot": 30.0,
             "mesh": 40.0}
REASAN, REA, PASS_THROUGH, END2END, CBF = "REASAN", "REA", "pass-through", "End2End", "CBF, no learning"
EXPERT, EXPERT_DIRECT, EXPERT_CBF = "expert (map)", "expert (map, no shield)", "expert (map) + CBF"
PREDICTIVE, EXPERT_PREDICTIVE = "predictive, no learning", "expert (map) + predictive"
MODULE_NAMES = {"reasan": REASAN, "rea": REA, "pass-through": PASS_THROUGH, "passthrough": PASS_THROUGH,
                "end2end": END2END, "cbf": CBF, "predictive": PREDICTIVE, "expert": EXPERT,
                "expert-direct": EXPERT_DIRECT, "expert-cbf": EXPERT_CBF, "expert-predictive": EXPERT_PREDICTIVE}
"""--modules names (case-insensitive) -> system labels."""
VALID_MODULES = "reasan, rea, cbf, predictive, expert, expert-cbf, expert-predictive, expert-direct, pass-through, end2end"
NON_LEARNED_SHIELD = {CBF: "cbf", EXPERT_CBF: "cbf", PREDICTIVE: "predictive", EXPERT_PREDICTIVE: "predictive"}
"""Rows whose shield is a filter over the rays instead of a model file -> which: the barrier filter
(reasan.experts.ray_cbf) or the predictive one (reasan.experts.ray_predictive)."""
RAY_SOURCES = ("gt", "estimator")
STATIC_RAYS = ("auto", "bvh", "primitives")
"""How the rays meet static geometry: a BVH (reasan.raycast.bvh), the primitive kernels, or auto: the BVH for mesh
scenes (they have no primitives), the primitives for layouts (on the CPU the culled kernels beat the BVH even in
the 40 x 40 maze: docs/performance.md); bvh and primitives agree within 1e-4 m."""


@dataclass
class ScenarioCfg:
    scenario: str = "scasparse"
    episodes: int = 10
    """Episodes per seed (parallel worlds; multirobot: episodes x robots worlds)."""
    seeds: tuple[int, ...] = (0,)
    rays: str = "gt"
    episode_s: float | None = None
    """None: EPISODE_S[scenario]."""
    goal_radius_m: float = 1.0
    goal_speed_m_s: float = 1.5
    goal_lateral_m_s: float = 1.0
    goal_backward_m_s: float = 1.0
    goal_yaw_gain: float = 1.5
    goal_max_yaw_rate_rad_s: float = 1.5
    obstacle_speed_m_s: tuple[float, float] = (0.5, 1.5)
    """U(a, b) per leg (the release's play speeds)."""
    termination_force_n: float = 1.0
    base_contact_n: float = 1.0
    min_upright_gravity_z: float = 0.75
    robots: int = 2
    multirobot_length_m: float = 8.0
    domain_rand: bool = True
    num_threads: int = 1
    pool_static: int = 128
    pool_radius_m: float = 8.0
    pool_refresh_s: float = 0.5
    """MuJoCo holds each world's nearest pool_static static obstacles within pool_radius_m, re-picked this often
    (mazes have ~775 wall boxes); the rays always see every obstacle."""
    nearest_for_rays: int = 32
    reaction_threshold_m_s: float = 0.3
    """multirobot: a reaction starts when |shield output - input command| (xy) rises above this."""
    onnx: bool = False
    mesh_scene: str | None = None
    """mesh: the scene file (TOML naming the mesh and its routes); None = the shipped office
    (reasan/cfg/scenes/office.toml)."""
    static_rays: str = "auto"
    """A key of STATIC_RAYS."""

    @property
    def duration_s(self) -> float:
        return float(self.episode_s if self.episode_s is not None else EPISODE_S[self.scenario])


@dataclass
class System:
    """One row of the tables: which modules run and from which files (resolved paths or None)."""

    label: str
    top: str
    """"nav" (the nav policy), "expert" (the map expert of reasan.experts.nav_expert in its place) or "goal" (the
    goal-direction command)."""
    loco: Path
    shield: Path | None = None
    nav: Path | None = None
    estimator: Path | None = None


def _how(module: str, folder: str) -> str:
    return {"loco": f"train one with `reasan-train loco` (then loco-stage2 --resume) and export it with "
                    f"`reasan-export RUN --out {folder}`",
            "shield": f"train one with `reasan-train shield`, then `reasan-train shield-stage2 --resume RUN`, and "
                      f"export it with `reasan-export RUN --out {folder}`",
            "nav": f"train one with `reasan-train nav` and export it with `reasan-export RUN --out {folder}`",
            "estimator": f"collect data with `reasan-train estimator --collect --out DATA`, then train and export it "
                         f"with `reasan-train estimator --data DATA --export {folder}`",
            }[module]


def require(module: str, path: Path | str | None, who: str, option: str) -> Path:
    """The resolved model path, or a one-line ReasanError naming the module and how to get it."""
    path = resolve_model_path(path if path is not None else MODELS_DIR / module)
    if not path.exists():
        raise ReasanError(f"{who} needs the {module} module: no model at {str(path)!r}; {_how(module, str(path))}, "
                          f"or pass {option} PATH")
    return path


def make_systems(modules, models_dir: Path | None = None, loco=None, shield=None, nav=None, estimator=None,
                 rays: str = "gt") -> list[System]:
    """Systems for ``modules`` (names of MODULE_NAMES); every model they need must exist (ReasanError
    naming the missing module and how to get it otherwise)."""
    models_dir = Path(models_dir) if models_dir is not None else MODELS_DIR
    if rays not in RAY_SOURCES:
        raise ReasanError(f"--rays {rays!r}; valid: {', '.join(RAY_SOURCES)}")
    labels = []
    for name in modules:
        label = MODULE_NAMES.get(str(name).strip().lower())
        if label is None:
            raise ReasanError(f"unknown module set {name!r}; valid --modules: {VALID_MODULES}")
        if label not in labels:
            labels.append(label)
    if not labels:
        raise ReasanError(f"--modules is empty; valid: {VALID_MODULES}")
    loco_path = require("loco", loco or models_dir / "loco", "every system", "--loco")
    systems = []
    for label in labels:
        if label == END2END:
            path = resolve_model_path(models_dir / "end2end")
            where = f"no model at {str(path)!r}" if not path.exists() else f"{str(path)!r} exists, but"
            raise ReasanError(f"End2End: {where} this version has no end-to-end task that trains or runs one "
                              f"(`reasan-train --help` lists the tasks); run reasan, rea or pass-through")
        est = None
        if rays == "estimator" and label not in (PASS_THROUGH, EXPERT_DIRECT):  # these two read no rays
            est = require("estimator", estimator or models_dir / "estimator", f"--rays estimator ({label})",
                          "--estimator")
        if label == REASAN:
            systems.append(System(label, "nav", loco_path,
                                  require("shield", shield or models_dir / "shield", "REASAN", "--shield"),
                                  require("nav", nav or models_dir / "nav", "REASAN", "--nav"), est))
        elif label in (REA, EXPERT):
            systems.append(System(label, "expert" if label == EXPERT else "goal", loco_path,
                                  require("shield", shield or models_dir / "shield", label, "--shield"), None, est))
        elif label in (EXPERT_DIRECT, EXPERT_CBF, EXPERT_PREDICTIVE):  # the map expert to the loco, or through a filter
            systems.append(System(label, "expert", loco_path, estimator=est if label != EXPERT_DIRECT else None))
        else:  # pass-through and the filters: no learned module above the loco
            systems.append(System(label, "goal", loco_path, estimator=est if label != PASS_THROUGH else None))
    return systems


def check_systems(cfg: ScenarioCfg, systems: list[System]) -> None:
    """One-line ReasanError for a system the scenario cannot run, before any work."""
    from reasan.eval.scene_batch import mesh_scene_path
    from reasan.experts.nav_expert import check_servable

    for s in systems:
        if s.top == "expert":
            check_servable(cfg.scenario, str(mesh_scene_path(cfg)), s.label)
        if cfg.onnx and (s.top == "expert" or s.label in NON_LEARNED_SHIELD):
            raise ReasanError(f"the {s.label!r} row has no ONNX model: run it without --onnx")


def check_cfg(cfg: ScenarioCfg) -> None:
    if cfg.scenario not in SCENARIOS:
        raise ReasanError(f"unknown scenario {cfg.scenario!r}; valid scenarios: {', '.join(SCENARIOS)}")
    if cfg.episodes < 1 or not cfg.seeds:
        raise ReasanError(f"--episodes and --seeds must be at least 1 (got {cfg.episodes} and {len(cfg.seeds)})")
    if cfg.rays not in RAY_SOURCES:
        raise ReasanError(f"--rays {cfg.rays!r}; valid: {', '.join(RAY_SOURCES)}")
    if cfg.static_rays not in STATIC_RAYS:
        raise ReasanError(f"--static-rays {cfg.static_rays!r}; valid: {', '.join(STATIC_RAYS)}")
    if cfg.scenario == "mesh" and cfg.static_rays == "primitives":
        raise ReasanError("--static-rays primitives: a mesh scene has no primitives; use auto or bvh")
    if cfg.mesh_scene is not None and cfg.scenario != "mesh":
        raise ReasanError(f"--mesh-scene goes with the mesh scenario, not {cfg.scenario!r}")
    if cfg.scenario == "multirobot" and cfg.robots < 2:
        raise ReasanError(f"multirobot needs at least 2 robots (got --robots {cfg.robots})")
    if cfg.duration_s <= 0:
        raise ReasanError(f"--episode-s must be positive (got {cfg.episode_s})")
