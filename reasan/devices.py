"""Device names: one place that turns a user's device (``cuda``, ``cuda:1``, a ``torch.device``) into the
indexed torch device and the warp device string that the kernels launch on; and the one place that imports warp."""

from __future__ import annotations

import contextlib
import ctypes
import importlib.util
import os
import sys

import torch

from reasan.errors import ReasanError


def _cuda_driver_loadable() -> bool:
    """Whether the CUDA driver library loads, by the names warp's loader tries on Linux."""
    for name in ("libcuda.so", "libcuda.so.1"):
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            continue
    return False


@contextlib.contextmanager
def _native_stderr_silenced():
    """File descriptor 2 goes to /dev/null inside (native code writes there, not to sys.stderr)."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def import_warp():
    """The warp module, set to log warnings and errors only (no start-up banner, no line per loaded kernel
    module), or None where warp is not installed. Call it before anything initialises warp. On Linux without
    a CUDA driver it initialises warp at once, without the warning its native loader prints then: a CPU
    machine is a supported place to run."""
    try:
        import warp as wp
    except ImportError:
        return None
    wp.config.log_level = wp.LOG_WARNING
    if sys.platform.startswith("linux") and not _cuda_driver_loadable():
        with _native_stderr_silenced():
            wp.init()
    return wp


def warp_has_cpu() -> bool:
    """Whether warp is installed with its CPU runtime (warp-clang); a CUDA-only build of warp lacks it."""
    wp = import_warp()
    if wp is None:
        return False
    wp.init()
    return wp.is_cpu_available()


def torch_device(device: str | torch.device) -> torch.device:
    """The indexed torch device: ``cuda`` becomes ``cuda:<current>``; a bad name is a one-line error."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as err:
        raise ReasanError(f"unknown device {str(device)!r} ({err}); use cpu, cuda or cuda:<index>") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ReasanError(f"device {str(device)!r} asked for, but torch sees no CUDA device; use --device cpu")
        index = torch.cuda.current_device() if dev.index is None else dev.index
        if index >= torch.cuda.device_count():
            raise ReasanError(f"device {str(device)!r}: only {torch.cuda.device_count()} CUDA device(s) here")
        return torch.device("cuda", index)
    if dev.type != "cpu":
        raise ReasanError(f"device {str(device)!r} is not supported; use cpu, cuda or cuda:<index>")
    return dev


def warp_device(device: str | torch.device) -> str:
    """The warp device string (``cpu`` or ``cuda:<index>``) of a torch device; warp's own
    ``device_from_torch`` rejects a CUDA device without an index."""
    dev = torch_device(device)
    return "cpu" if dev.type == "cpu" else f"cuda:{dev.index}"


def require_warp_backend(device: str | torch.device) -> torch.device:
    """Check everything ``--backend warp`` needs before any work: one line naming what is missing."""
    missing = [pkg for pkg, module in (("warp-lang==1.20.1", "warp"), ("mujoco-warp==4.0.0", "mujoco_warp"))
               if importlib.util.find_spec(module) is None]
    if missing:
        raise ReasanError(f"--backend warp needs {' and '.join(p.split('==')[0] for p in missing)}: "
                          f"pip install {' '.join(missing)}; or use --backend cpu")
    if str(device).startswith("cuda") and not torch.cuda.is_available():
        raise ReasanError(f"--backend warp on {device} but torch sees no CUDA device; use --backend cpu")
    dev = torch_device(device)
    if dev.type == "cpu" and not warp_has_cpu():
        raise ReasanError("--backend warp on cpu needs warp's CPU runtime (warp-clang), which this warp install "
                          "lacks; use --backend cpu or a CUDA device")
    return dev
