"""Safety-shield benchmark in CPU MuJoCo: the frozen loco policy walks the Go2 under the shield's output
(ShieldEnv, fidelity "physics", domain randomisation on, seeded), for a trained shield ("REA") and the
pass-through baseline (output = input command); ``fidelity="kinematic"`` runs the same scenarios in the training
fidelity instead. Three scenarios, every episode a parallel world of one env:

- herding: zero input command, no static obstacles, one SoftChase cylinder (r 0.3 m) at exactly 1.0 m/s
  starting 3-4 m away at a random bearing, aimed at the robot; a trial succeeds when no undesired body
  touches anything (contact count > 0) and the robot does not go down during ``herding_s``.
- softchase: the training scene at curriculum level 9 (static tile + 3 SoftChase obstacles of random shape at
  0.5-1.5 m/s, the play/data-collection speeds) under the env's own random commands (all three random types;
  stage 2's returning commands off by default, ``softchase_returning`` turns them on for the first third);
  an episode succeeds when it runs ``softchase_s`` without any undesired contact and without termination.
- free space: no obstacles at all, the env's own random commands (as in its obstacle-free episodes); the
  mean |shield output - input command| per step, xy norm (m/s) and w_z (rad/s): the price of the shield
  where there is nothing to avoid.

The shield sees ``env.proprio_obs(noise=False)`` and ``env.ray_obs(noise=False)`` (play uses ground-truth
rays). Each world stops counting at its first undesired contact or termination; a policy row's LSTM is
reset whenever its world resets. Sim failures ("unstable" worlds) are left out of every rate and counted.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import torch

from reasan.deploy.model_check import check_model
from reasan.deploy.policy import Policy
from reasan.errors import ReasanError
from reasan.eval import metrics
from reasan.progress import bar, sim_bar
from reasan.policies.frozen import load_frozen
from reasan.scene.motion import MotionCfg
from reasan.tasks.bodies import loco_policy_path
from reasan.tasks.ray_task import FIDELITIES
from reasan.tasks.shield import PROPRIO_DIM, ShieldEnv, ShieldEnvCfg
from reasan.interface import NUM_RAYS
from reasan.paths import MODELS_DIR

DEFAULT_SHIELD = MODELS_DIR / "shield"
DEFAULT_LOCO = MODELS_DIR / "loco"
SCENARIOS = ("herding", "softchase", "free_space")
REA, PASS_THROUGH, CBF, EXPERT = "REA", "pass-through", "CBF, no learning", "expert (privileged)"
PREDICTIVE, RAY_PREDICTIVE = "predictive expert (privileged)", "predictive, no learning"
ROWS = {"rea": REA, "pass-through": PASS_THROUGH, "cbf": CBF, "expert": EXPERT, "predictive": PREDICTIVE,
        "ray-predictive": RAY_PREDICTIVE}
"""--modules names of the shield benchmark -> row labels."""
COMMAND_SLICE = slice(6, 9)
"""Where the input command sits in the shield's proprio observation."""


@dataclass
class ShieldBenchCfg:
    episodes: int = 100
    """Trials per scenario and seed (parallel worlds)."""
    seeds: tuple[int, ...] = (0,)
    loco_model: str = str(DEFAULT_LOCO)
    domain_rand: bool = True
    num_threads: int = 1
    herding_s: float = 8.0
    herding_speed_m_s: float = 1.0
    herding_start_m: tuple[float, float] = (3.0, 4.0)
    herding_shape: int = 1
    """DYNAMIC_SHAPES index: 1 = cylinder r 0.3 m."""
    herding_level: int = 3
    """Any level >= 3 activates one SoftChase obstacle (floor(0.4 level), capped at max_dynamic = 1)."""
    softchase_s: float = 20.0
    softchase_level: int = 9
    softchase_speed_m_s: tuple[float, float] = (0.5, 1.5)
    softchase_returning: bool = False
    free_s: float = 10.0
    fidelity: str = "physics"
    """physics (CPU MuJoCo, the frozen loco walks) or kinematic (the training fidelity: the loco's fitted response
    moves the body), to tell what a shield learned from what the loco makes of it."""


class PassThrough(Policy):
    """The no-shield baseline: returns the input command from the proprio observation unchanged."""

    family = "shield"
    num_actions = 3
    metadata: dict = {}

    def __init__(self, batch: int = 1):
        self.batch = batch
        self.input_dims = {"proprio": PROPRIO_DIM, "rays": NUM_RAYS}
        self.obs_dim = PROPRIO_DIM + NUM_RAYS

    def reset(self, mask=None) -> None:
        """Stateless."""

    def act(self, proprio: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
        self.check_inputs((proprio, rays))
        return proprio[:, COMMAND_SLICE].clone()


def load_shield(path: Path | None, batch: int) -> Policy:
    """A shield policy (checkpoint, run folder, .onnx or exported model folder) for ``batch`` worlds;
    one-line ReasanError when it is missing or not a shield."""
    path = Path(path) if path is not None else DEFAULT_SHIELD
    if not path.exists():
        where = "no shield model at" if path == DEFAULT_SHIELD else "shield model"
        raise ReasanError(f"{where} {str(path)!r}{'' if path == DEFAULT_SHIELD else ' not found'}; pass --shield PATH "
                          f"or train one (reasan-train shield, then shield-stage2 --resume) and export it with "
                          f"reasan-export RUN --out models/shield")
    return load_frozen(path, "shield", batch, slot="the shield benchmark")


def make_rows(names: list[str], batch: int, shield_model: Path | None, loco_model) -> dict[str, Policy]:
    """The benchmark's rows by --modules name (ROWS): the learned shield, the pass-through baseline, the barrier
    filter over the rays (reasan.experts.ray_cbf), the privileged barrier expert (reasan.experts.teacher), the
    privileged predictive expert (reasan.experts.predictive) and the predictive filter over the rays
    (reasan.experts.ray_predictive)."""
    from reasan.experts.ray_cbf import RayCbfShield
    from reasan.experts.ray_predictive import RayPredictiveShield
    from reasan.experts.teacher import PrivilegedPredictiveShield, PrivilegedShield

    rows: dict[str, Policy] = {}
    for name in names:
        key = name.strip().lower()
        if key not in ROWS:
            raise ReasanError(f"unknown shield benchmark row {name!r}; valid --modules: {', '.join(ROWS)}")
        label = ROWS[key]
        if label in rows:
            continue
        if label == REA:
            rows[label] = load_shield(shield_model, batch)
        elif label == PASS_THROUGH:
            rows[label] = PassThrough(batch)
        elif label == CBF:
            rows[label] = RayCbfShield.for_loco(batch, loco_model)
        elif label == RAY_PREDICTIVE:
            rows[label] = RayPredictiveShield.for_loco(batch, loco_model)
        elif label == PREDICTIVE:
            rows[label] = PrivilegedPredictiveShield(batch)
        else:
            rows[label] = PrivilegedShield(batch)
    if not rows:
        raise ReasanError(f"--modules is empty; valid for the shield benchmark: {', '.join(ROWS)}")
    return rows


def check_loco(loco_model: str | Path) -> None:
    """Raise unless the loco model exists and fits this version's interface (reasan.deploy.model_check)."""
    if not Path(loco_model).exists():
        raise ReasanError(f"no loco model at {str(loco_model)!r}; the shield benchmark walks the robot with it "
                          f"(train one with reasan-train loco and export it with reasan-export RUN --out models/loco)")
    check_model(loco_policy_path(Path(loco_model)), "loco", "the shield benchmark's loco")


def check_bench(bench: ShieldBenchCfg) -> None:
    """One-line ReasanError for a fidelity the benchmark does not know or a loco model it cannot use."""
    if bench.fidelity not in FIDELITIES:
        raise ReasanError(f"shield benchmark fidelity {bench.fidelity!r}; valid: {', '.join(FIDELITIES)}")
    check_loco(bench.loco_model)


# -- scenario env configs ------------------------------------------------------------------------------
def _scenario_cfg(bench: ShieldBenchCfg, seed: int, duration_s: float) -> ShieldEnvCfg:
    cfg = ShieldEnvCfg(num_envs=bench.episodes, seed=seed, fidelity=bench.fidelity, backend="cpu", sim_device="cpu",
                       num_threads=bench.num_threads, domain_rand=bench.domain_rand, loco_model=str(bench.loco_model))
    cfg.episode_length_s = duration_s + 1.0  # no timeout reset inside the measured window
    cfg.scene.bank_size = min(cfg.scene.bank_size, max(bench.episodes, 8))
    return cfg


def herding_env_cfg(bench: ShieldBenchCfg, seed: int) -> ShieldEnvCfg:
    cfg = _scenario_cfg(bench, seed, bench.herding_s)
    cfg.stage = 2
    cfg.commands.returning_fraction = 0.0
    cfg.curriculum.fixed_level = bench.herding_level
    cfg.curriculum.max_dynamic = 1
    cfg.curriculum.no_obstacle_prob = 0.0
    cfg.scene.static_obstacles = False
    cfg.scene.dynamic_shape = bench.herding_shape
    cfg.motion = MotionCfg(speed_range_m_s=(bench.herding_speed_m_s, bench.herding_speed_m_s),
                           start_radius_m=tuple(bench.herding_start_m))
    return cfg


def softchase_env_cfg(bench: ShieldBenchCfg, seed: int) -> ShieldEnvCfg:
    cfg = _scenario_cfg(bench, seed, bench.softchase_s)
    cfg.stage = 2
    if not bench.softchase_returning:
        cfg.commands.returning_fraction = 0.0
    cfg.curriculum.fixed_level = bench.softchase_level
    cfg.curriculum.no_obstacle_prob = 0.0
    cfg.motion = MotionCfg(speed_range_m_s=tuple(bench.softchase_speed_m_s))
    return cfg


def free_space_env_cfg(bench: ShieldBenchCfg, seed: int) -> ShieldEnvCfg:
    cfg = _scenario_cfg(bench, seed, bench.free_s)
    cfg.stage = 1  # no moving obstacles, no returning commands
    cfg.scene.static_obstacles = False
    cfg.curriculum.no_obstacle_prob = 1.0  # the training's obstacle-free episodes (their command statistics)
    return cfg


# -- rollout -------------------------------------------------------------------------------------------
@dataclass
class Rollout:
    """Per world (N,): what stopped it (first undesired contact / termination), how long it ran, and the sums
    of |output - input command| over its counted steps."""

    contact: torch.Tensor
    terminated: torch.Tensor
    unstable: torch.Tensor
    steps: torch.Tensor
    step_dt: float
    lin_diff_sum: torch.Tensor
    yaw_diff_sum: torch.Tensor
    reasons: dict[str, torch.Tensor] = field(default_factory=dict)

    @property
    def valid(self) -> torch.Tensor:
        return ~self.unstable

    @property
    def exposure_s(self) -> float:
        return float(self.steps[self.valid].sum()) * self.step_dt


def rollout(env: ShieldEnv, shield: Policy, duration_s: float, hold_commands: torch.Tensor | None = None,
            stop_on_contact: bool = True, frame_callback: Callable | None = None) -> Rollout:
    """Run every world of ``env`` for ``duration_s`` under ``shield`` (batch = env.num_envs); ``hold_commands``
    (N, 3) replaces the env's command sampling. ``frame_callback(env)`` runs after every step."""
    n = env.num_envs
    if shield.batch != n:
        raise ReasanError(f"shield policy holds {shield.batch} LSTM state(s) but the benchmark runs {n} worlds")
    shield.reset()
    if hold_commands is not None:
        env.set_commands(hold_commands)
    active = torch.ones(n, dtype=torch.bool)
    contact, terminated, unstable = (torch.zeros(n, dtype=torch.bool) for _ in range(3))
    reasons: dict[str, torch.Tensor] = {}
    steps = torch.zeros(n, dtype=torch.long)
    lin_sum, yaw_sum = torch.zeros(n, dtype=torch.float64), torch.zeros(n, dtype=torch.float64)
    sim = sim_bar(duration_s, "simulating")
    for _ in range(int(round(duration_s / env.step_dt))):
        sim.update(env.step_dt)
        proprio, rays = env.proprio_obs(noise=False), env.ray_obs(noise=False)
        action = shield.act(proprio, rays).to(env.device)
        diff = (action.cpu() - proprio[:, COMMAND_SLICE].cpu()).double()
        lin_sum += torch.where(active, diff[:, :2].norm(dim=1), 0.0)
        yaw_sum += torch.where(active, diff[:, 2].abs(), 0.0)
        _, _, dones, extras = env.step(action)
        dones = dones.cpu()
        time_outs = extras["time_outs"].cpu()
        steps += active.long()
        hit = active & (env.contact.undesired_count.cpu() > 0)
        died = active & dones & ~time_outs
        broke = active & time_outs  # the window ends before the env's timeout: this is a sim failure
        for name, flag in env._died_reasons.items():
            reasons[name] = reasons.get(name, torch.zeros(n, dtype=torch.bool)) | (died & flag.cpu())
        contact |= hit
        terminated |= died
        unstable |= broke
        active &= ~(died | broke | (hit if stop_on_contact else torch.zeros_like(hit)))
        if bool(dones.any()):
            shield.reset(dones)
            if hold_commands is not None:  # worlds that reset keep their held command
                env.commands[dones.to(env.device)] = hold_commands.to(env.device)[dones.to(env.device)]
                env.command_time_left_s[dones.to(env.device)] = math.inf
        if frame_callback is not None:
            frame_callback(env)
        if not bool(active.any()):
            break
    sim.close()
    return Rollout(contact, terminated, unstable, steps, env.step_dt, lin_sum, yaw_sum, reasons)


def _valid_percent(flags: torch.Tensor, r: Rollout) -> float:
    return metrics.percent(flags[r.valid].tolist())


def herding_metrics(r: Rollout) -> dict[str, float]:
    failed = r.contact | r.terminated
    return {"collision_free_percent": _valid_percent(~failed, r),
            "termination_percent": _valid_percent(r.terminated, r),
            "collisions_per_min": metrics.collisions_per_minute(int(r.contact[r.valid].sum()), r.exposure_s),
            "unstable_episodes": float(r.unstable.sum())}


def softchase_metrics(r: Rollout) -> dict[str, float]:
    labels = ["termination" if t else "collision" if c else "success"
              for t, c in zip(r.terminated[r.valid].tolist(), r.contact[r.valid].tolist())]
    rates = metrics.outcome_percentages(labels, ("success", "collision", "termination"))
    return {"success_percent": rates["success"], "collision_percent": rates["collision"],
            "termination_percent": rates["termination"],
            "collisions_per_min": metrics.collisions_per_minute(int(r.contact[r.valid].sum()), r.exposure_s),
            "unstable_episodes": float(r.unstable.sum())}


def free_space_metrics(r: Rollout) -> dict[str, float]:
    steps = float(r.steps[r.valid].sum())
    return {"lin_diff_m_s": float(r.lin_diff_sum[r.valid].sum()) / steps if steps else math.nan,
            "yaw_diff_rad_s": float(r.yaw_diff_sum[r.valid].sum()) / steps if steps else math.nan,
            "contact_percent": _valid_percent(r.contact, r),
            "termination_percent": _valid_percent(r.terminated, r),
            "unstable_episodes": float(r.unstable.sum())}


def _bound(env: ShieldEnv, shield: Policy) -> ShieldEnv:
    """Hand the env to a shield that reads its ground truth (the privileged expert row)."""
    if hasattr(shield, "bind"):
        shield.bind(env)
    return env


def run_scenario(name: str, shield: Policy, bench: ShieldBenchCfg, seed: int,
                 frame_callback: Callable | None = None) -> dict[str, float]:
    """One scenario, one seed, one policy -> its metrics."""
    check_bench(bench)
    if name == "herding":
        env = _bound(ShieldEnv(herding_env_cfg(bench, seed)), shield)
        r = rollout(env, shield, bench.herding_s, hold_commands=torch.zeros(env.num_envs, 3),
                    frame_callback=frame_callback)
        return herding_metrics(r)
    if name == "softchase":
        env = _bound(ShieldEnv(softchase_env_cfg(bench, seed)), shield)
        return softchase_metrics(rollout(env, shield, bench.softchase_s, frame_callback=frame_callback))
    if name == "free_space":
        env = _bound(ShieldEnv(free_space_env_cfg(bench, seed)), shield)
        return free_space_metrics(rollout(env, shield, bench.free_s, frame_callback=frame_callback))
    raise ReasanError(f"unknown shield scenario {name!r}; valid: {', '.join(SCENARIOS)}")


def run_benchmark(shields: dict[str, Policy], bench: ShieldBenchCfg, scenarios=SCENARIOS,
                  progress: Callable[[str], None] | None = None, frame_callback: Callable | None = None) -> dict:
    """{"config": ..., scenario: {policy label: {metric: {"mean", "std", "per_seed"}}}} (JSON-able).

    ``frame_callback(env)`` (video) runs on every step of the first policy's first seed of each scenario."""
    check_bench(bench)
    config = json.loads(json.dumps(asdict(bench)))  # tuples -> lists: the dict equals its JSON round trip
    results: dict = {"config": {**config, "policies": list(shields), "scenarios": list(scenarios)}}
    with bar(len(scenarios) * len(shields) * len(bench.seeds), "shield benchmark", unit="run") as runs:
        for name in scenarios:
            results[name] = {}
            for i, (label, policy) in enumerate(shields.items()):
                per_seed = []
                for j, seed in enumerate(bench.seeds):
                    if progress is not None:
                        progress(f"{name} / {label} / seed {seed}")
                    callback = frame_callback if i == 0 and j == 0 else None
                    per_seed.append(run_scenario(name, policy, bench, seed, frame_callback=callback))
                    runs.update()
                results[name][label] = metrics.summarize_seeds(per_seed)
    return results


TABLE_ROWS = (
    ("herding", "collision_free_percent", "herding: no collision %", 1),
    ("herding", "collisions_per_min", "herding: collisions / min", 2),
    ("softchase", "success_percent", "softchase: success %", 1),
    ("softchase", "collision_percent", "softchase: collision (no fall) %", 1),
    ("softchase", "termination_percent", "softchase: termination %", 1),
    ("softchase", "collisions_per_min", "softchase: collisions / min", 2),
    ("free_space", "lin_diff_m_s", "free space: |out - cmd| xy m/s", 3),
    ("free_space", "yaw_diff_rad_s", "free space: |out - cmd| w_z rad/s", 3),
    ("free_space", "termination_percent", "free space: termination %", 1),
)


def format_results(results: dict) -> str:
    labels = list(results["config"]["policies"])
    rows = [(text, {lab: results[scen][lab][key] for lab in labels if key in results[scen].get(lab, {})}, digits)
            for scen, key, text, digits in TABLE_ROWS if scen in results]
    cfg = results["config"]
    seeds = cfg["seeds"]
    title = (f"shield benchmark: {cfg['episodes']} episodes x {len(seeds)} seed(s) {seeds}, mean ± std over seeds "
             + (f"(CPU MuJoCo, domain randomisation {'on' if cfg['domain_rand'] else 'off'})"
                if cfg.get("fidelity", "physics") == "physics" else "(kinematic fidelity: the loco's fitted response)"))
    table = metrics.format_table(rows, labels, title)
    unstable = {f"{scen}/{lab}": results[scen][lab]["unstable_episodes"]["mean"] * len(seeds)
                for scen in SCENARIOS if scen in results for lab in labels}
    broken = {k: int(v) for k, v in unstable.items() if v > 0}
    return table + (f"\nsim failures left out: {broken}" if broken else "")
