"""Where a nav student departs from the map expert (reasan.experts.imitation_gap): the student drives the nav-distill
env (kinematic, through the frozen shield) and each step's command is compared with the expert's label.

    python scripts/imitation_gap.py CHECKPOINT --shield models/shield [--steps 300] [--set agent.expert.<key>=...]

The checkpoint's own distillation settings (its expert's) apply; --set items override them.
"""

from __future__ import annotations

import argparse
import tempfile

import torch

from reasan.cli.train import build_parser, resolve_cfg
from reasan.experts.imitation_gap import format_gap, measure_gap
from reasan.tasks.registry import get_task
from reasan.train.runner import Trainer


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoint", help="a nav or nav-distill checkpoint (policy.pt of an exported nav works)")
    p.add_argument("--shield", default="models/shield")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="nav-distill config overrides")
    args = p.parse_args()
    argv = ["nav-distill", "--resume", args.checkpoint, "--shield", args.shield, "--num-envs", str(args.num_envs),
            "--device", "cpu", "--seed", str(args.seed), "--set", "agent.expert_drives_iterations=0"]
    for item in args.set:
        argv += ["--set", item]
    task = get_task("nav-distill")
    cfg, resume = resolve_cfg(build_parser().parse_args(argv))
    torch.manual_seed(args.seed)
    env = task.make_env(cfg.env)
    with tempfile.TemporaryDirectory() as tmp:
        alg = Trainer(task, cfg.env, cfg.agent, env, tmp, device="cpu", resume=resume).alg
    print(format_gap(measure_gap(alg, env, args.steps, cfg.agent.expert.max_yaw_rate_rad_s)))


if __name__ == "__main__":
    main()
