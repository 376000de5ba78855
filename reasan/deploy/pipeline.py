"""The deployed REASAN stack on ONNX Runtime, one 50 Hz tick at a time: estimator -> nav -> shield -> loco.

Any prefix of the chain runs: loco alone (velocity command given), shield + loco (command given), nav +
shield + loco (goal given); the rays come from the sensors (ground truth, 180 normalised values) or from
the estimator on raw LiDAR grids. Each module keeps its own LSTM state and the previous action its
observation needs; ``reset()`` zeroes all of it. Observations are built from each model's metadata
exactly as the training tasks build them (reasan.tasks.loco for the loco policy, paper Sec. III-B and III-C for
shield and nav), and every model is checked against its neighbours when the pipeline is constructed.

Usable from any Python program (a ROS 2 node: docs/deploy.md)::

    pipe = Pipeline.from_models_dir("models", modules=("shield", "loco"))
    out = pipe.tick(Sensors(gyro=..., gravity=..., joint_pos=..., joint_vel=..., rays=..., command=...))
    send_to_pd(out.joint_targets)
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from reasan.artifacts import POLICY_FILE, POLICY_INT8_FILE, sha256_file
from reasan.deploy.estimator import ESTIMATOR_FILE, OnnxEstimator, estimator_onnx
from reasan.deploy.model_check import check_family, check_ray_count
from reasan.deploy.policy import OnnxPolicy, all_finite
from reasan.errors import ReasanError
from reasan.interface import (GRID_SHAPE, LOCO_COMMAND_HIGH, LOCO_COMMAND_LOW, NAV_PROPRIO_LAYOUT, NUM_RAYS,
                              SHIELD_PROPRIO_LAYOUT)

MODULES = ("estimator", "nav", "shield", "loco")
"""Top to bottom; data flows estimator -> nav -> shield -> loco."""
CHAINS = (("loco",), ("shield", "loco"), ("nav", "shield", "loco"))
"""The policy chains a pipeline can run (the estimator may precede the last two)."""
RAY_SOURCES = ("gt", "estimator")
PRECISIONS = {"int8": POLICY_INT8_FILE, "float": POLICY_FILE}
"""Policy graph per precision; int8 is the default (reasan.policies.quantize)."""


_DEFAULT_PROPRIO = {"shield": SHIELD_PROPRIO_LAYOUT, "nav": NAV_PROPRIO_LAYOUT}
_SOURCE_SIZES = {
    # loco observation terms (reasan.interface.LOCO_OBS_LAYOUT)
    "base_ang_vel_b": 3, "projected_gravity": 3, "command_lin_vel_xy": 2, "command_ang_vel_z": 1,
    "joint_pos_minus_default": 12, "joint_vel": 12, "last_action": None,
    # shield / nav proprio terms (reasan.deploy.metadata)
    "input_velocity_command": 3, "goal_pos_xy_yaw_frame": 2,
}
"""Every observation term the pipeline can fill, with its size (last_action: the module's action count)."""


LOCO_METADATA_FIELDS = ("joint_names", "default_joint_pos_rad", "obs_layout", "action_scale", "hip_scale_factor",
                        "action_smoothing")
"""What the pipeline reads from a loco model's metadata to build its observation and joint targets."""


def require_fields(metadata: dict, fields: tuple[str, ...], path: Path, module: str) -> None:
    """One-line ReasanError naming the first of ``fields`` that ``metadata`` lacks."""
    missing = [f for f in fields if f not in metadata]
    if missing:
        raise ReasanError(f"{module} model {str(path)!r}: its metadata lacks {missing[0]!r}"
                          f"{f' (and {len(missing) - 1} more)' if len(missing) > 1 else ''}, which the pipeline needs; "
                          f"re-export it with reasan-export")


class PipelineWarning(UserWarning):
    """Modules were trained against other lower modules than the ones loaded."""


@dataclass
class Sensors:
    """One tick's inputs (float arrays; body frame; policy joint order).

    rays: ground-truth 180 rays, normalised (1.0 = 3 m), ray k at -180 + 2k deg counter-clockwise;
    lidar_grid: (30, 180) metres for the estimator; goal: (x, y) m in the yaw-only base frame (nav);
    command: (v_x m/s, v_y m/s, w_z rad/s) for the top module when there is no nav policy."""

    gyro: np.ndarray
    """Base angular velocity, rad/s, body frame (3)."""
    gravity: np.ndarray
    """Projected gravity R^T (0, 0, -1) (3)."""
    joint_pos: np.ndarray
    """rad (12)."""
    joint_vel: np.ndarray
    """rad/s (12)."""
    rays: np.ndarray | None = None
    lidar_grid: np.ndarray | None = None
    goal: np.ndarray | None = None
    command: np.ndarray | None = None


@dataclass
class PipelineOutput:
    joint_targets: np.ndarray
    """q* rad (12, policy order): what the PD controller gets (after smoothing 0.8 and the action scales)."""
    loco_action: np.ndarray
    """Raw loco network output (12)."""
    loco_command: np.ndarray
    """The command the loco policy received, clamped into [LOCO_COMMAND_LOW, LOCO_COMMAND_HIGH] (3)."""
    shield_command: np.ndarray | None = None
    """Raw shield output (3), where a shield runs."""
    nav_command: np.ndarray | None = None
    """Raw nav output (3), where a nav policy runs."""
    rays: np.ndarray | None = None
    """The 180 normalised rays the shield and nav saw (estimated or given)."""
    timings_ms: dict[str, float] = field(default_factory=dict)
    """Wall time of each module's inference this tick."""


def missing_model_message(module: str, path: Path) -> str:
    """The one-line error for a module file that is not there, saying how to make it."""
    folder = path.parent
    if module == "estimator":
        how = f"train it with `reasan-train estimator` (writes {folder}/{ESTIMATOR_FILE})"
    elif path.name == POLICY_INT8_FILE and (folder / POLICY_FILE).is_file():
        return (f"pipeline module {module!r}: {str(path)!r} not found (an export older than the int8 graphs); add it "
                f"with `reasan-export --quantize {folder}`, or load the float graphs "
                f"(Pipeline.from_models_dir(..., precision='float'))")
    else:
        how = f"train it with `reasan-train {module}` and run `reasan-export RUN --out {folder}`"
    return (f"pipeline module {module!r}: {str(path)!r} not found; {how}, or copy {folder.name}/ from the "
            f"shipped models/ folder")


def _vector(value, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``value`` as float32 of ``shape`` (a flat one of the right size is reshaped); finiteness is checked by the
    caller, once for all of a tick's sensors."""
    if value is None:
        raise ReasanError(f"Sensors.{name} is missing; this pipeline needs it every tick")
    x = np.asarray(value, dtype=np.float32)
    if x.shape != shape:
        if x.size == int(np.prod(shape)) and len(shape) == 1:
            x = x.reshape(shape)
        else:
            raise ReasanError(f"Sensors.{name} has shape {x.shape}; expected {shape}")
    return x


def _read_sensors(sensors: Sensors, fields: dict[str, tuple[int, ...]]) -> dict[str, np.ndarray]:
    """The ``fields`` of ``sensors`` (name -> shape) checked and converted; one reduction tests them all for NaN and
    inf, and only then is the culprit looked for."""
    values = {name: _vector(getattr(sensors, name), shape, name) for name, shape in fields.items()}
    if not all_finite(np.concatenate([x.reshape(-1) for x in values.values()])):
        bad = next(name for name, x in values.items() if not all_finite(x))
        raise ReasanError(f"Sensors.{bad} contains NaN or inf; check that sensor")
    return values


def _layout_plan(layout: list[dict], module: str, action_size: int) -> list[tuple[str, np.ndarray]]:
    """(source name, per-element scale) for each observation term; unknown terms are an error."""
    plan = []
    for term in layout:
        name, size = term["name"], int(term["size"])
        if name not in _SOURCE_SIZES:
            raise ReasanError(f"{module} model observes {name!r}, which the pipeline cannot fill; "
                              f"re-export it with this version of reasan")
        expected = action_size if _SOURCE_SIZES[name] is None else _SOURCE_SIZES[name]
        if size != expected:
            raise ReasanError(f"{module} model's observation term {name!r} has {size} values; the pipeline has {expected}")
        plan.append((name, np.full(size, float(term["scale"]), np.float32)))
    return plan


class _ObsBuilder:
    """A model's observation from named sources: the terms concatenated in layout order, times one flat scale
    vector (one concatenate and one multiply per tick)."""

    def __init__(self, plan: list[tuple[str, np.ndarray]]):
        self.names = [name for name, _ in plan]
        self.scale = np.concatenate([scale for _, scale in plan])[None]

    def __call__(self, sources: dict[str, np.ndarray]) -> np.ndarray:
        """(1, obs_dim) float32."""
        return np.concatenate([sources[name] for name in self.names])[None] * self.scale


class Pipeline:
    """estimator -> nav -> shield -> loco on ONNX Runtime (CPU, ``num_threads`` intra-op threads each).

    Give the ONNX files of the modules to run: ``loco`` always; ``shield`` for shield + loco; ``nav``
    (with ``shield``) for the full chain; ``estimator`` to estimate the rays from LiDAR grids instead of
    taking ``Sensors.rays``."""

    def __init__(self, loco: Path, shield: Path | None = None, nav: Path | None = None,
                 estimator: Path | None = None, num_threads: int = 1):
        if nav is not None and shield is None:
            raise ReasanError("a pipeline with a nav policy needs a shield below it (nav -> shield -> loco)")
        if estimator is not None and shield is None:
            raise ReasanError("the estimator only feeds the shield and nav policies; add a shield or drop the estimator")
        paths = {"estimator": estimator, "nav": nav, "shield": shield, "loco": loco}
        self.paths = {m: Path(p) for m, p in paths.items() if p is not None}
        for module, path in self.paths.items():
            if not path.is_file():
                raise ReasanError(missing_model_message(module, path))
        self.modules = tuple(m for m in MODULES if m in self.paths)
        self.policies: dict[str, OnnxPolicy] = {}
        for module in ("nav", "shield", "loco"):
            if module in self.paths:
                self.policies[module] = self._load_policy(module, self.paths[module], num_threads)
        self.estimator = OnnxEstimator(self.paths["estimator"], num_threads) if estimator is not None else None
        self._check_loco()
        for module in ("shield", "nav"):
            if module in self.policies:
                self._check_ray_policy(module)
        self._check_lineage()
        # the Sensors fields every tick needs, with their shapes
        self._fields = {"gyro": (3,), "gravity": (3,), "joint_pos": (12,), "joint_vel": (12,)}
        if "shield" in self.policies:
            self._fields.update({"lidar_grid": GRID_SHAPE} if self.estimator is not None else {"rays": (NUM_RAYS,)})
        self._fields.update({"goal": (2,)} if "nav" in self.policies else {"command": (3,)})
        self.reset()

    # -- construction --------------------------------------------------------------------------------
    @classmethod
    def from_models_dir(cls, models_dir: Path, modules=("nav", "shield", "loco"), rays: str = "gt",
                        num_threads: int = 1, precision: str = "int8") -> "Pipeline":
        """models/<module>/policy_int8.onnx (``precision="float"``: policy.onnx) for each of ``modules`` (a chain of
        CHAINS, any order); ``rays="estimator"`` adds models/estimator/ (its one-tick graph: estimator_onnx)."""
        models_dir = Path(models_dir)
        chosen = tuple(m for m in MODULES if m in set(modules))
        unknown = sorted(set(modules) - set(MODULES))
        if unknown or "estimator" in chosen:
            bad = ", ".join(map(repr, unknown)) if unknown else "'estimator'"
            raise ReasanError(f"modules {bad} not allowed; choose one of {', '.join('+'.join(c) for c in CHAINS)} "
                              f"(the estimator is chosen with rays='estimator')")
        if chosen not in CHAINS:
            raise ReasanError(f"modules {'+'.join(chosen)} do not form a chain; choose one of "
                              f"{', '.join('+'.join(c) for c in CHAINS)}")
        if precision not in PRECISIONS:
            raise ReasanError(f"precision={precision!r}; choose {' or '.join(map(repr, PRECISIONS))}")
        if rays not in RAY_SOURCES:
            raise ReasanError(f"rays={rays!r}; choose 'gt' (Sensors.rays) or 'estimator' (Sensors.lidar_grid)")
        if rays == "estimator" and chosen == ("loco",):
            raise ReasanError("rays='estimator' needs a shield: the loco policy does not see rays")
        paths = {m: models_dir / m / PRECISIONS[precision] for m in chosen}
        if rays == "estimator":
            paths["estimator"] = estimator_onnx(models_dir / "estimator")
        return cls(num_threads=num_threads, **paths)

    @staticmethod
    def _load_policy(module: str, path: Path, num_threads: int) -> OnnxPolicy:
        policy = OnnxPolicy(path, batch=1, num_threads=num_threads)
        check_family(policy.family, module, path, f"the pipeline's {module} slot")
        return policy

    def _check_loco(self) -> None:
        loco = self.policies["loco"]
        meta = loco.metadata
        if list(loco.input_dims) != ["obs"]:
            raise ReasanError(f"loco model {str(self.paths['loco'])!r} takes inputs {list(loco.input_dims)}; expected 'obs'")
        require_fields(meta, LOCO_METADATA_FIELDS, self.paths["loco"], "loco")
        names = meta["joint_names"]
        if loco.num_actions != len(names) or len(meta["default_joint_pos_rad"]) != len(names):
            raise ReasanError(f"loco model has {loco.num_actions} actions for {len(names)} joints; re-export it")
        self._loco_plan = _layout_plan(meta["obs_layout"], "loco", loco.num_actions)
        size = sum(len(s) for _, s in self._loco_plan)
        if size != loco.input_dims["obs"]:
            raise ReasanError(f"loco model's obs_layout sums to {size} but its graph takes {loco.input_dims['obs']}")
        layout = dict(self._loco_plan)
        self._loco_obs = _ObsBuilder(self._loco_plan)
        command_scale = np.concatenate([layout["command_lin_vel_xy"], layout["command_ang_vel_z"]])
        if not np.allclose(command_scale, meta.get("command_scale", command_scale)):
            raise ReasanError(f"loco model's obs_layout command scales {command_scale.tolist()} disagree with its "
                              f"command_scale {meta['command_scale']}; re-export it")
        self._q0 = np.asarray(meta["default_joint_pos_rad"], np.float64)
        self._q0_f32 = self._q0.astype(np.float32)
        scales = np.full(len(names), float(meta["action_scale"]))
        scales[["hip" in n for n in names]] *= float(meta["hip_scale_factor"])
        self._action_scales = scales
        self._alpha = float(meta["action_smoothing"])
        self._command_low = np.asarray(LOCO_COMMAND_LOW, np.float32)
        self._command_high = np.asarray(LOCO_COMMAND_HIGH, np.float32)

    def _check_ray_policy(self, module: str) -> None:
        policy = self.policies[module]
        path = str(self.paths[module])
        if set(policy.input_dims) != {"proprio_obs", "ray_obs"}:
            raise ReasanError(f"{module} model {path!r} takes inputs {list(policy.input_dims)}; "
                              f"expected proprio_obs and ray_obs")
        check_ray_count(policy.input_dims, module, self.paths[module], "the pipeline")
        if policy.num_actions != 3:
            raise ReasanError(f"{module} model {path!r} outputs {policy.num_actions} values; a velocity command has 3")
        layout = policy.metadata.get("proprio_layout") or [
            {"name": n, "size": s, "scale": c} for n, s, c in _DEFAULT_PROPRIO[module]]
        plan = _layout_plan(layout, module, policy.num_actions)
        size = sum(len(s) for _, s in plan)
        if size != policy.input_dims["proprio_obs"]:
            raise ReasanError(f"{module} model's proprio_layout sums to {size} but its graph takes "
                              f"{policy.input_dims['proprio_obs']}")
        if module == "shield" and "goal_pos_xy_yaw_frame" in dict(plan):
            raise ReasanError(f"{path!r} observes a goal: it is a nav model exported as 'shield'")
        setattr(self, f"_{module}_obs", _ObsBuilder(plan))

    def _check_lineage(self) -> None:
        """Warn when an upper module records other lower-module weights than those loaded."""
        self._sha = {m: sha256_file(self.paths[m]) for m in self.policies}
        hashes = {}
        for module, sha in self._sha.items():
            meta = self.policies[module].metadata
            # an int8 copy stands for its float graph, an export for the checkpoint it came from
            shas = {sha, meta.get("quantized_from_sha256"), meta.get("checkpoint_sha256")}
            sibling = self.paths[module].with_name("policy.pt")
            if sibling.is_file():  # a module trained against the exported weights records policy.pt's hash
                shas.add(sha256_file(sibling))
            hashes[module] = shas
        for upper in ("shield", "nav"):
            if upper not in self.policies:
                continue
            recorded = self.policies[upper].metadata.get("lower_modules")
            for lower in ("shield", "loco") if upper == "nav" else ("loco",):
                loaded = self._describe(lower)
                if recorded is None or lower not in recorded:
                    warnings.warn(f"{upper} model {str(self.paths[upper])!r} records no {lower} model it was trained "
                                  f"against; cannot check it against {loaded}", PipelineWarning, stacklevel=3)
                    continue
                rec = recorded[lower]
                if rec.get("sha256") is None:
                    warnings.warn(f"{upper} model {str(self.paths[upper])!r} was trained against {lower} "
                                  f"{rec.get('path')!r}, which was missing at export, so it cannot be checked against "
                                  f"{loaded}", PipelineWarning, stacklevel=3)
                elif rec["sha256"] not in hashes[lower]:
                    warnings.warn(f"{upper} model {str(self.paths[upper])!r} was trained against {lower} "
                                  f"{rec.get('path')!r} (task {rec.get('task')}, iteration {rec.get('iteration')}, sha256 "
                                  f"{rec['sha256'][:12]}) but the pipeline loads {loaded}; the pair is untested",
                                  PipelineWarning, stacklevel=3)

    def _describe(self, module: str) -> str:
        meta = self.policies[module].metadata
        return (f"{module} {str(self.paths[module])!r} (task {meta.get('task')}, iteration {meta.get('iteration')}, "
                f"sha256 {self._sha[module][:12]})")

    # -- running ---------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Zero every LSTM state, previous action and the estimator's history (start of an episode)."""
        for policy in self.policies.values():
            policy.reset()
        if self.estimator is not None:
            self.estimator.reset()
        self._prev = {m: np.zeros(p.num_actions, np.float32) for m, p in self.policies.items()}

    def tick(self, sensors: Sensors) -> PipelineOutput:
        """One 50 Hz step of every module, top to bottom."""
        values = _read_sensors(sensors, self._fields)
        gyro, gravity, q, qd = values["gyro"], values["gravity"], values["joint_pos"], values["joint_vel"]
        timings: dict[str, float] = {}
        out = {}
        rays = values.get("rays")
        if self.estimator is not None:
            start = time.perf_counter()
            rays = self.estimator(values["lidar_grid"], gravity, gyro)
            timings["estimator"] = (time.perf_counter() - start) * 1e3
        if "nav" in self.policies:
            goal = values["goal"]
            sources = {"base_ang_vel_b": gyro, "projected_gravity": gravity, "goal_pos_xy_yaw_frame": goal,
                       "last_action": self._prev["nav"]}
            command = self._run("nav", timings, self._nav_obs(sources), rays[None])
            out["nav_command"] = command
        else:
            command = values["command"]
        if "shield" in self.policies:
            sources = {"base_ang_vel_b": gyro, "projected_gravity": gravity, "input_velocity_command": command,
                       "last_action": self._prev["shield"]}
            command = self._run("shield", timings, self._shield_obs(sources), rays[None])
            out["shield_command"] = command
        loco_command = np.clip(command, self._command_low, self._command_high)
        prev = self._prev["loco"]
        sources = {"base_ang_vel_b": gyro, "projected_gravity": gravity, "command_lin_vel_xy": loco_command[:2],
                   "command_ang_vel_z": loco_command[2:], "joint_pos_minus_default": q - self._q0_f32,
                   "joint_vel": qd, "last_action": prev}
        action = self._run("loco", timings, self._loco_obs(sources))
        smoothed = self._alpha * action.astype(np.float64) + (1.0 - self._alpha) * prev.astype(np.float64)
        targets = self._q0 + self._action_scales * smoothed
        return PipelineOutput(joint_targets=targets, loco_action=action, loco_command=loco_command, rays=rays,
                              timings_ms=timings, **out)

    def _run(self, module: str, timings: dict, *inputs: np.ndarray) -> np.ndarray:
        start = time.perf_counter()
        action = self.policies[module].act(*inputs, check=False)[0]  # built from checked sensors, sizes checked at load
        timings[module] = (time.perf_counter() - start) * 1e3
        if not all_finite(action):
            raise ReasanError(f"the {module} policy produced non-finite outputs; check its model file")
        self._prev[module] = action
        return action
