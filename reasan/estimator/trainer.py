"""Supervised training of the estimator: AdamW, cosine learning-rate decay over the epochs, grad-norm
clipping, one progress line per epoch, TensorBoard scalars and resumable checkpoints.

A run folder holds ``last.pt`` (rewritten atomically after every epoch and every ``checkpoint_every_min``
inside one: model, optimizer, scheduler, epoch, batches done in the current epoch, random state, best
validation loss, config), ``best.pt`` (the same, for the epoch with the lowest validation loss) and the
TensorBoard event files. An epoch over 5e5 frames takes over an hour on a small CPU, so a run stopped
inside one resumes at its next batch, with the same sample order. Validation always uses the conservative loss, whatever loss the
variant trains with, so that variants compare; it also reports the mean absolute ray error in metres.
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import itertools
import math
import time
from pathlib import Path

import torch
import torch.nn as nn
from torch.utils.data import DataLoader, Dataset
from torch.utils.tensorboard import SummaryWriter

from reasan import config
from reasan.errors import ReasanError
from reasan.estimator.loss import conservative_loss, huber_loss
from reasan.estimator.model import build_estimator
from reasan.interface import GRID_RANGE_M
from reasan.progress import bar
from reasan.train.checkpoint import save_atomic

CHECKPOINT_FORMAT = "reasan-estimator-checkpoint"
LAST, BEST = "last.pt", "best.pt"


@dataclasses.dataclass
class EstimatorTrainCfg:
    variant: str = "main"
    """main, gru, convgru or agg (the main network trained with plain Huber loss)."""
    lr: float = 1e-4
    weight_decay: float = 1e-4
    epochs: int = 100
    """Length of the cosine schedule and of the run (a resume with more epochs stretches the schedule)."""
    batch_frames: int = 256
    """Samples (frames, each with its 15-frame history) per optimizer step, drawn at random."""
    grad_clip: float = 1.0
    """Max global gradient norm."""
    seed: int = 0
    num_workers: int = 0
    """DataLoader worker processes."""
    device: str | None = None
    """Torch device; None = cuda if available, else cpu."""
    checkpoint_every_min: float = 10.0
    """Minutes between saves of last.pt inside an epoch."""
    bn_recalibration_batches: int = 8
    """Training batches over which BatchNorm statistics are recomputed after each epoch (0 = keep the running
    averages); see recalibrate_batchnorm."""


def _cosine(epoch: int, epochs: int) -> float:
    """Learning-rate factor: 1 at epoch 0, 0 at ``epochs`` (cosine annealing to zero)."""
    return 0.5 * (1.0 + math.cos(math.pi * min(epoch, epochs) / epochs))


def resolve_device(device: str | None) -> str:
    if device is None:
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ReasanError(f"device {device!r} but torch sees no CUDA device; use --device cpu")
    return device


def load_estimator_checkpoint(path: Path) -> dict:
    """A ``last.pt``/``best.pt`` file, or a run folder's ``last.pt``; one-line error if it is not one."""
    path = Path(path)
    if path.is_dir():
        path = path / LAST
    if not path.is_file():
        raise ReasanError(f"no estimator checkpoint at {str(path)!r}; pass a run folder of reasan-train estimator or its .pt file")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # corrupt or foreign file
        raise ReasanError(f"cannot read checkpoint {str(path)!r} ({type(err).__name__}); is it an estimator checkpoint?") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise ReasanError(f"{str(path)!r} is not an estimator checkpoint (written by reasan-train estimator)")
    ckpt["path"] = str(path)
    return ckpt


def load_initial_weights(path: Path) -> dict:
    """{"variant", "model", "path"} from an exported estimator (its folder or estimator.pt) or a training
    checkpoint (a run folder, last.pt or best.pt): the weights a new run starts from."""
    path = Path(path)
    exported = path / "estimator.pt" if path.is_dir() else path
    if exported.is_file() and exported.name == "estimator.pt":
        ckpt = torch.load(exported, map_location="cpu", weights_only=True)
        if not isinstance(ckpt, dict) or not {"variant", "model"} <= ckpt.keys():
            raise ReasanError(f"{str(exported)!r} is not an exported estimator (written by reasan-train estimator --export)")
        return {"variant": ckpt["variant"], "model": ckpt["model"], "path": str(exported)}
    return load_estimator_checkpoint(path)


def load_weights(model: nn.Module, ckpt: dict, variant: str) -> None:
    """Load ``ckpt``'s weights into ``model`` (of ``variant``); one-line error if variant or shapes differ."""
    if ckpt["variant"] != variant:
        raise ReasanError(f"checkpoint {ckpt['path']!r} is of estimator variant {ckpt['variant']!r}, not {variant!r}; "
                          f"pass --variant {ckpt['variant']} or start a new run")
    own = model.state_dict()
    theirs = ckpt["model"]
    wrong = sorted(k for k in own.keys() | theirs.keys() if k not in own or k not in theirs or own[k].shape != theirs[k].shape)
    if wrong:
        raise ReasanError(f"checkpoint {ckpt['path']!r} does not fit the {variant!r} estimator: {len(wrong)} tensors "
                          f"missing or of another shape (first {wrong[0]!r}); it is from another version")
    model.load_state_dict(theirs)


@torch.no_grad()
def recalibrate_batchnorm(model: nn.Module, batches, device: str) -> int:
    """Replace every BatchNorm's running statistics by their plain average over ``batches`` (an iterable of
    (grid, imu, ...) tuples), computed with the final weights and dropout off: the statistics that inference
    sees. The running averages lag the weights by about 1/momentum steps, and some frame-encoder channels
    vary by under 1e-2, so after an epoch at lr 3e-4 they gave the fast estimator a validation loss of 0.18
    where recalibrated statistics give 0.018. Returns the number of batches used; the model is left in eval
    mode."""
    norms = [m for m in model.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]
    if not norms:
        return 0
    momenta = [m.momentum for m in norms]
    saved = [(m.running_mean.clone(), m.running_var.clone(), m.num_batches_tracked.clone()) for m in norms]
    model.eval()
    for m in norms:
        m.reset_running_stats()
        m.momentum = None  # cumulative average
        m.train()
    used = 0
    try:
        for grid, imu, *_ in batches:
            model(grid.to(device, non_blocking=True), imu.to(device, non_blocking=True))
            used += 1
    finally:
        for m, momentum, old in zip(norms, momenta, saved):
            m.momentum = momentum
            if used == 0:  # no data: keep the running averages rather than the reset ones
                m.running_mean.copy_(old[0]), m.running_var.copy_(old[1]), m.num_batches_tracked.copy_(old[2])
        model.eval()
    return used


class EstimatorTrainer:
    """Trains one estimator on ``train_data`` and validates on ``val_data`` (items (grid, imu, rays) as
    ShardDataset's); checkpoints go to ``run_dir``. ``resume``: a run folder or checkpoint to continue
    from (its variant must be ``cfg.variant``)."""

    def __init__(self, cfg: EstimatorTrainCfg, train_data: Dataset, val_data: Dataset, run_dir: Path,
                 resume: Path | None = None):
        self.cfg, self.train_data, self.val_data = cfg, train_data, val_data
        self.run_dir = Path(run_dir)
        self.device = resolve_device(cfg.device)
        torch.manual_seed(cfg.seed)
        self.model = build_estimator(cfg.variant).to(self.device)
        self.loss_fn = huber_loss if cfg.variant == "agg" else conservative_loss
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(self.optimizer, functools.partial(_cosine, epochs=cfg.epochs))
        self.epoch = 0
        """Completed epochs."""
        self.best_val_loss = self.val_loss = math.inf
        self.train_seconds = 0.0
        self.epoch_batches, self.epoch_loss_sum, self.epoch_samples = 0, 0.0, 0
        """Progress inside epoch ``self.epoch``: batches done, their summed loss and sample count."""
        if resume is not None:
            self._resume(resume)

    def _resume(self, path: Path) -> None:
        ckpt = load_estimator_checkpoint(path)
        load_weights(self.model, ckpt, self.cfg.variant)
        self.optimizer.load_state_dict(ckpt["optimizer"])
        self.scheduler.load_state_dict(ckpt["scheduler"])
        self.epoch, self.best_val_loss = int(ckpt["epoch"]), float(ckpt["best_val_loss"])
        self.val_loss = float(ckpt["val_loss"])
        self.epoch_batches = int(ckpt.get("epoch_batches", 0))
        self.epoch_loss_sum, self.epoch_samples = float(ckpt.get("epoch_loss_sum", 0.0)), int(ckpt.get("epoch_samples", 0))
        if "rng_state" in ckpt:
            torch.set_rng_state(ckpt["rng_state"])
        # the saved learning rate is the old schedule's; with more epochs the first resumed epoch would run at it
        # (0 after a finished cosine), so set this epoch's rate on the stretched schedule now
        for group, base_lr in zip(self.optimizer.param_groups, self.scheduler.base_lrs):
            group["lr"] = base_lr * _cosine(self.epoch, self.cfg.epochs)
        self.train_seconds = float(ckpt["train_seconds"])
        inside = f", batch {self.epoch_batches}" if self.epoch_batches else ""
        print(f"resumed from {ckpt['path']} at epoch {self.epoch}{inside}")

    def _loader(self, data: Dataset, shuffle: bool, epoch: int, skip_batches: int = 0) -> DataLoader:
        """Batches of ``data``; shuffled in an order seeded by ``epoch`` (so a resumed epoch replays it), the
        first ``skip_batches`` left out."""
        order = (torch.randperm(len(data), generator=torch.Generator().manual_seed(self.cfg.seed + epoch)) if shuffle
                 else torch.arange(len(data)))
        # a generator of its own: without one, each iterator draws its worker seed from the global generator,
        # whose state (dropout's) a resumed epoch restores
        return DataLoader(data, batch_size=self.cfg.batch_frames, sampler=order[skip_batches * self.cfg.batch_frames:].tolist(),
                          num_workers=self.cfg.num_workers, pin_memory=self.device.startswith("cuda"),
                          generator=torch.Generator().manual_seed(self.cfg.seed + epoch))

    def _save(self, name: str) -> None:
        save_atomic({
            "format": CHECKPOINT_FORMAT, "variant": self.cfg.variant, "epoch": self.epoch, "val_loss": self.val_loss,
            "best_val_loss": self.best_val_loss, "train_seconds": self.train_seconds, "cfg": config.to_dict(self.cfg),
            "model": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(), "epoch_batches": self.epoch_batches,
            "epoch_loss_sum": self.epoch_loss_sum, "epoch_samples": self.epoch_samples, "rng_state": torch.get_rng_state(),
        }, self.run_dir / name)

    def _save_inside_epoch(self, total: torch.Tensor, count: int, seconds: float) -> None:
        self.epoch_loss_sum, self.epoch_samples = float(total), count
        self.train_seconds += seconds
        self._save(LAST)

    def train_epoch(self, epoch: int, progress_every_s: float | None = None, deadline: float | None = None) -> float | None:
        """The rest of one pass over the training data (from batch ``self.epoch_batches``); the epoch's mean
        training loss (the variant's loss), or None if the ``deadline`` (a time.time()) came first, after
        at least one batch: then last.pt holds the place in the epoch. With progress_every_s, a progress bar on a
        terminal (reasan.progress), else a line (batch, running loss, epoch ETA) at most that often."""
        self.model.train()
        total, count = torch.tensor(self.epoch_loss_sum, device=self.device), self.epoch_samples
        loader = self._loader(self.train_data, True, epoch, skip_batches=self.epoch_batches)
        num_batches = self.epoch_batches + len(loader)
        started = last_print = last_save = time.time()
        batches = bar(num_batches, f"epoch {epoch + 1}", unit="batch", disable=progress_every_s is None,
                      initial=self.epoch_batches)
        for done, (grid, imu, rays) in enumerate(loader, start=1):
            grid, imu, rays = (x.to(self.device, non_blocking=True) for x in (grid, imu, rays))
            loss = self.loss_fn(self.model(grid, imu), rays)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(self.model.parameters(), self.cfg.grad_clip)
            self.optimizer.step()
            total += loss.detach() * len(rays)
            count += len(rays)
            self.epoch_batches += 1
            batches.update()
            if not batches.disable and done % 20 == 0:  # float() waits for the device: not every batch
                batches.set_postfix_str(f"loss {float(total) / count:.4f}", refresh=False)
            now = time.time()
            if batches.disable and progress_every_s is not None and now - last_print >= progress_every_s:
                last_print = now
                eta_s = (now - started) / done * (len(loader) - done)
                print(f"  epoch {epoch + 1} batch {self.epoch_batches}/{num_batches} | loss {float(total) / count:.4f} | "
                      f"epoch ETA {datetime.timedelta(seconds=int(eta_s))}", flush=True)
            if deadline is not None and now >= deadline and done < len(loader):
                batches.close()
                self._save_inside_epoch(total, count, now - last_save)
                return None
            if now - last_save >= self.cfg.checkpoint_every_min * 60.0:
                self._save_inside_epoch(total, count, now - last_save)
                last_save = now
        batches.close()
        self.train_seconds += time.time() - last_save
        self.scheduler.step()
        self.epoch_batches, self.epoch_loss_sum, self.epoch_samples = 0, 0.0, 0
        return float(total) / max(count, 1)

    def recalibrate(self, epoch: int) -> int:
        """recalibrate_batchnorm over ``cfg.bn_recalibration_batches`` random training batches (seeded by epoch)."""
        if self.cfg.bn_recalibration_batches < 1:
            return 0
        loader = self._loader(self.train_data, True, 10_000 + epoch)
        return recalibrate_batchnorm(self.model, itertools.islice(loader, self.cfg.bn_recalibration_batches), self.device)

    @torch.inference_mode()
    def evaluate(self) -> tuple[float, float]:
        """(conservative loss, mean absolute ray error in m) over the validation data, batch-size weighted."""
        self.model.eval()
        loss, abs_err, count = torch.zeros((), device=self.device), torch.zeros((), device=self.device), 0
        for grid, imu, rays in self._loader(self.val_data, False, 0):
            grid, imu, rays = (x.to(self.device, non_blocking=True) for x in (grid, imu, rays))
            pred = self.model(grid, imu)
            loss += conservative_loss(pred, rays) * len(rays)
            abs_err += (pred - rays).abs().mean() * len(rays)
            count += len(rays)
        return float(loss) / count, float(abs_err) / count * GRID_RANGE_M

    def train(self, max_minutes: float | None = None, verbose: bool = True) -> list[dict]:
        """Train from the current place to ``cfg.epochs``; with ``max_minutes``, stop at the budget, inside an
        epoch if need be (after at least one batch; last.pt then holds the place for a resume). Returns one
        record per epoch finished: epoch (1-based), train_loss, val_loss, val_mae_m, lr, seconds (this call's
        share of the epoch)."""
        epochs, records = self.cfg.epochs, []
        writer = SummaryWriter(log_dir=str(self.run_dir), flush_secs=10)
        started = time.time()
        deadline = None if max_minutes is None else started + max_minutes * 60.0
        try:
            for epoch in range(self.epoch, epochs):
                if deadline is not None and records and time.time() >= deadline:
                    if verbose:
                        print(f"time budget of {max_minutes:g} min reached after epoch {self.epoch}")
                    break
                t0 = time.time()
                lr = self.optimizer.param_groups[0]["lr"]
                train_loss = self.train_epoch(epoch, progress_every_s=30.0 if verbose else None, deadline=deadline)
                if train_loss is None:
                    if verbose:
                        print(f"time budget of {max_minutes:g} min reached in epoch {epoch + 1} at batch "
                              f"{self.epoch_batches}; {self.run_dir / LAST} holds the place (continue with --resume)")
                    break
                if not math.isfinite(train_loss):
                    raise ReasanError(f"training diverged at epoch {epoch + 1} (loss {train_loss}); lower the learning rate")
                t_val = time.time()
                self.recalibrate(epoch)
                val_loss, mae_m = self.evaluate()
                seconds = time.time() - t0
                self.epoch, self.val_loss = epoch + 1, val_loss
                self.train_seconds += time.time() - t_val
                if val_loss < self.best_val_loss:
                    self.best_val_loss = val_loss
                    self._save(BEST)
                self._save(LAST)
                for tag, value in (("Loss/train", train_loss), ("Loss/val", val_loss), ("Val/mae_m", mae_m), ("Train/lr", lr)):
                    writer.add_scalar(tag, value, self.epoch)
                records.append({"epoch": self.epoch, "train_loss": train_loss, "val_loss": val_loss, "val_mae_m": mae_m,
                                "lr": lr, "seconds": seconds})
                if verbose:
                    done = time.time() - started
                    eta_s = done / len(records) * (epochs - self.epoch)
                    if max_minutes is not None:
                        eta_s = min(eta_s, max(max_minutes * 60.0 - done, 0.0))
                    print(f"epoch {self.epoch}/{epochs} | train {train_loss:.4f} | val {val_loss:.4f} "
                          f"(best {self.best_val_loss:.4f}) | MAE {mae_m:.3f} m | lr {lr:.2e} | {seconds:.0f} s | "
                          f"ETA {datetime.timedelta(seconds=int(eta_s))}", flush=True)
        finally:
            writer.close()
        return records
