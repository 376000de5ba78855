"""The training part of ``reasan-train estimator``: train (or resume) on shard folders, optionally export.

Raises ReasanError for user mistakes; the reasan-train entry point prints them as one line.
"""

from __future__ import annotations

import argparse
import datetime
from pathlib import Path

from reasan import config
from reasan.errors import ReasanError
from reasan.estimator.dataset import ShardDataset
from reasan.estimator.export import export_estimator
from reasan.estimator.model import ESTIMATORS
from reasan.cli.outputs import check_positive
from reasan.deploy.model_folder import check_replaceable
from reasan.devices import torch_device
from reasan.progress import set_quiet
from reasan.estimator.trainer import (BEST, LAST, EstimatorTrainCfg, EstimatorTrainer, load_estimator_checkpoint,
                                      load_initial_weights, load_weights)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="reasan-train estimator",
                                description="train the exteroceptive estimator on collected shards")
    p.add_argument("--data", type=Path, required=True, help="folder with train/ and val/ shard folders")
    p.add_argument("--variant", choices=list(ESTIMATORS), default=None,
                   help="network (Table II ablations; agg = main network with plain Huber loss); default main")
    p.add_argument("--epochs", type=int, default=None, help="total epochs (default 100)")
    p.add_argument("--minutes", type=float, default=None, help="wall-clock budget; training stops at it, inside an epoch if need be, with last.pt saved for --resume")
    p.add_argument("--resume", type=Path, default=None, help="run folder (or its last.pt) to continue")
    p.add_argument("--init", type=Path, default=None,
                   help="start a new run from these weights: an exported estimator folder or a run's checkpoint "
                        "(fresh optimizer and schedule; the variant defaults to theirs)")
    p.add_argument("--run-dir", type=Path, default=None, help="default: the resumed run, else runs/estimator-<variant>-<time>")
    p.add_argument("--device", default=None, help="torch device (default: cuda if available, else cpu)")
    p.add_argument("--batch-frames", type=int, default=None, help="samples per optimizer step (default 256)")
    p.add_argument("--lr", type=float, default=None, help="peak learning rate (default 1e-4)")
    p.add_argument("--num-workers", type=int, default=None, help="DataLoader worker processes (default 0)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--export", type=Path, default=None, metavar="DIR", help="export best.pt to DIR after training")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr (drawn only on a terminal)")
    return p


def resolve_cfg(args, init: dict | None = None) -> EstimatorTrainCfg:
    """Defaults, or the resumed run's config, with the command line's options on top; ``init``: the --init
    weights (load_initial_weights), whose variant is the default."""
    cfg = EstimatorTrainCfg()
    if args.resume is not None:
        cfg = config.from_dict(EstimatorTrainCfg, load_estimator_checkpoint(args.resume)["cfg"])
    if init is not None:
        cfg.variant = init["variant"]
    for field, value in (("variant", args.variant), ("epochs", args.epochs), ("device", args.device),
                         ("batch_frames", args.batch_frames), ("lr", args.lr), ("num_workers", args.num_workers),
                         ("seed", args.seed)):
        if value is not None:
            setattr(cfg, field, value)
    if cfg.epochs < 1 or cfg.batch_frames < 1:
        raise ReasanError(f"--epochs and --batch-frames must be >= 1, got {cfg.epochs} and {cfg.batch_frames}")
    if not cfg.lr > 0.0:
        raise ReasanError(f"--lr must be positive, got {cfg.lr}")
    if cfg.num_workers < 0:
        raise ReasanError(f"--num-workers must be at least 0, got {cfg.num_workers}")
    check_positive(minutes=args.minutes)
    torch_device(cfg.device or "cpu")
    return cfg


def train_main(argv: list[str]) -> dict:
    """Parse ``argv`` (the options after ``reasan-train estimator``), train, optionally export.
    Returns {"run_dir", "records" (per epoch trained), "export" (summary or None)}."""
    args = build_parser().parse_args(argv)
    set_quiet(args.quiet)
    if args.resume is not None and args.init is not None:  # before any file is read
        raise ReasanError("--resume continues a run and --init starts one from other weights; pass one of them")
    init = None if args.init is None else load_initial_weights(args.init)
    cfg = resolve_cfg(args, init)
    for split in ("train", "val"):
        if not (args.data / split).is_dir():
            raise ReasanError(f"--data {str(args.data)!r} has no {split}/ folder; collect it with reasan-train estimator --collect")
    if args.run_dir is not None:
        run_dir = args.run_dir
    elif args.resume is not None:
        run_dir = args.resume if args.resume.is_dir() else args.resume.parent
    else:
        run_dir = Path("runs") / f"estimator-{cfg.variant}-{datetime.datetime.now():%Y%m%d-%H%M%S}"
    if args.resume is None and any((run_dir / name).exists() for name in (LAST, BEST)):
        raise ReasanError(f"run folder {str(run_dir)!r} already holds estimator checkpoints; continue it with "
                          f"--resume {run_dir} or choose another --run-dir")
    if args.export is not None:
        check_replaceable(args.export, "estimator", "estimator", force=False, source=run_dir, flag="--export")
    train_data, val_data = ShardDataset(args.data / "train"), ShardDataset(args.data / "val")
    trainer = EstimatorTrainer(cfg, train_data, val_data, run_dir, resume=args.resume)
    if init is not None:
        load_weights(trainer.model, init, cfg.variant)
        print(f"starting from the weights of {args.init}")
    print(f"training estimator {cfg.variant!r} on {len(train_data)} frames ({len(val_data)} validation) on "
          f"{trainer.device}; checkpoints in {run_dir}")
    records = trainer.train(max_minutes=args.minutes)
    summary = None
    if args.export is not None and not (run_dir / BEST).is_file():
        print(f"no epoch has finished in {run_dir} yet, so there is no best.pt to export; continue with --resume {run_dir}")
    elif args.export is not None:
        summary = export_estimator(run_dir / BEST, args.export)
        print(f"exported {run_dir / BEST} to {args.export} (parity {summary['parity_max_abs_error']:.1e})")
    return {"run_dir": run_dir, "records": records, "export": summary}


def estimator_main(argv: list[str]) -> None:
    """reasan-train estimator [--collect ...]: collect LiDAR data with the shield running, or train on it."""
    if "--collect" in argv:
        from reasan.estimator.collect import collect_main

        collect_main([a for a in argv if a != "--collect"])
    else:
        train_main(argv)
