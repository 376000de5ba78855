"""Write models/<module>/card.json from an export, an evaluation and the training record.

usage: python scripts/model_card.py models/loco --eval eval.json --trained-on "..." --minutes 42 \
           [--gpu-minutes 0] [--notes "..."]
"""

from __future__ import annotations

import argparse
import datetime
import json
from pathlib import Path

import torch


PROVENANCE_KEYS = ("checkpoint", "task", "family", "iteration", "total_env_steps", "train_seconds",
                   "parity_max_abs_error", "step_parity_max_abs_error", "int8_relative_error")
"""export.json keys that describe where the model came from rather than how to run it."""


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("model_dir", type=Path)
    p.add_argument("--eval", type=Path, required=True, help="evaluation JSON (reasan-play walk --eval --out, reasan-play shield-bench --out)")
    p.add_argument("--trained-on", required=True, help="hardware, e.g. '2-core CPU (dev machine)'")
    p.add_argument("--minutes", type=float, required=True, help="wall-clock training minutes")
    p.add_argument("--gpu-minutes", type=float, default=0.0)
    p.add_argument("--notes", default="")
    p.add_argument("--data", default=None, help="estimator: the collection it trained on, in words")
    p.add_argument("--stages", type=Path, nargs="*", default=[],
                   help="checkpoints that ended earlier training stages (their iterations and minutes are listed)")
    args = p.parse_args()
    export = json.loads((args.model_dir / "export.json").read_text())
    if export["family"] == "estimator":
        return estimator_card(args, export)
    card = {
        "module": export["family"],
        "task": export["task"],
        "date": datetime.date.today().isoformat(),
        "iterations": export["iteration"] + 1,
        "env_steps": export["total_env_steps"],
        "trained_on": args.trained_on,
        "training_minutes": args.minutes,
        "gpu_minutes": args.gpu_minutes,
        "onnx_parity_max_abs_error": export["parity_max_abs_error"],
        "evaluation": json.loads(args.eval.read_text()),
        "interface": {k: v for k, v in export.items() if k not in PROVENANCE_KEYS},
        "notes": args.notes,
    }
    infos = torch.load(args.model_dir / "policy.pt", map_location="cpu", weights_only=False)["infos"]
    card["config"] = {"env": infos["env_cfg"], "agent": infos["agent_cfg"]}
    card["source_checkpoint"] = Path(export["checkpoint"]).name
    card["stages"] = []
    for stage in args.stages:
        ckpt = torch.load(stage, map_location="cpu", weights_only=False)
        info = ckpt["infos"]
        card["stages"].append({"checkpoint": stage.name, "task": info["task"], "iterations": int(ckpt["iter"]) + 1,
                               "fidelity": info["env_cfg"].get("fidelity"), "env_steps": info.get("total_env_steps"),
                               "train_minutes": round(info.get("train_seconds", 0.0) / 60.0, 1)})
    (args.model_dir / "card.json").write_text(json.dumps(card, indent=2) + "\n")
    print(f"wrote {args.model_dir / 'card.json'}")


def estimator_card(args, export: dict) -> None:
    """The estimator's card: epochs, data and losses from its training checkpoint instead of PPO iterations."""
    from reasan.estimator.model import build_estimator, count_parameters

    source = Path(export["checkpoint"])  # the training checkpoint holds the config and the time trained
    ckpt = torch.load(source, map_location="cpu", weights_only=False)
    card = {
        "module": "estimator", "variant": export["variant"], "date": datetime.date.today().isoformat(),
        "epochs": export["epochs"], "val_conservative_loss": export["val_loss"], "trained_on": args.trained_on,
        "training_minutes": args.minutes, "gpu_minutes": args.gpu_minutes,
        "parameters": count_parameters(build_estimator(export["variant"])),
        "onnx_parity_max_abs_error": export["parity_max_abs_error"],
        "step_onnx_parity_max_abs_error": export.get("step_parity_max_abs_error"),
        "evaluation": json.loads(args.eval.read_text()),
        "interface": {k: v for k, v in export.items() if k not in PROVENANCE_KEYS + ("variant", "epochs", "val_loss")},
        "train_seconds": ckpt["train_seconds"], "config": ckpt["cfg"], "source_checkpoint": source.name,
        "data": args.data, "notes": args.notes,
    }
    (args.model_dir / "card.json").write_text(json.dumps(card, indent=2) + "\n")
    print(f"wrote {args.model_dir / 'card.json'}")


if __name__ == "__main__":
    main()
