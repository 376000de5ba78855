"""Model files: which file a path stands for (one rule), ONNX Runtime sessions and metadata with one-line
errors for missing, corrupt or truncated files, fingerprints for lineage checks. Needs only onnxruntime
(torch is imported only to read a ``.pt``), so the robot-side runtime uses it too."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import onnxruntime as ort

from reasan.errors import ReasanError
from reasan.interface import METADATA_KEY
from reasan.paths import resolve_model_path


def onnx_session(path: str | Path, num_threads: int | None = None) -> ort.InferenceSession:
    """A CPU InferenceSession of ``path`` (with ``num_threads``: that many intra-op threads and one inter-op thread,
    as the runtime and its benchmarks run); a file ONNX Runtime cannot read is a ReasanError naming it."""
    path = Path(path)
    if not path.is_file():
        raise ReasanError(f"ONNX model {str(path)!r} not found; export one with reasan-export RUN --out DIR")
    options = None
    if num_threads is not None:
        options = ort.SessionOptions()
        options.intra_op_num_threads = num_threads
        options.inter_op_num_threads = 1
    try:
        return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as err:  # onnxruntime raises its own Fail/InvalidProtobuf/... types
        reason = str(err).strip().splitlines()[0][:160] if str(err).strip() else type(err).__name__
        raise ReasanError(f"{str(path)!r} is not a valid ONNX model ({reason}); re-export it with reasan-export") from None


def session_metadata(session: ort.InferenceSession) -> dict:
    """The reasan metadata dict of a session ({} when the model carries none)."""
    meta = session.get_modelmeta().custom_metadata_map
    return json.loads(meta[METADATA_KEY]) if METADATA_KEY in meta else {}


def onnx_metadata(path: str | Path) -> dict:
    """The reasan metadata dict of an ``.onnx`` file ({} when it carries none)."""
    return session_metadata(onnx_session(path))


# -- finding the file a path stands for ---------------------------------------------------------------
FORMS = ("onnx", "torch", "any")
KIND_FILES = {"policy": ("policy.onnx", "policy.pt"), "estimator": ("estimator.onnx", "estimator.pt")}
"""Exported folder contents per kind: (ONNX file, torch weights)."""
POLICY_FILE = KIND_FILES["policy"][0]
POLICY_INT8_FILE = "policy_int8.onnx"
"""A policy's int8 copy, exported beside policy.onnx (reasan.policies.quantize); the pipeline's default."""
ESTIMATOR_STEP_FILE = "estimator_step.onnx"
"""The estimator's one-tick graph, exported beside estimator.onnx (reasan.interface.ESTIMATOR_STEP_INPUTS)."""
_CKPT = re.compile(r"model_(\d+)\.pt")
RUN_CHECKPOINTS = {"estimator": ("best.pt", "last.pt")}
"""Checkpoints of a training run folder per kind (policies: the highest model_<it>.pt)."""


def resolve_model_file(path: str | Path, kind: str = "policy", form: str = "any") -> Path:
    """The one file a model path stands for, by one rule.

    A file is itself. In a folder, ``form="onnx"`` takes the exported ``<kind>.onnx``; ``form="torch"``
    takes the exported ``<kind>.pt``, else the run's checkpoint (a policy run's highest ``model_<it>.pt``,
    an estimator run's ``best.pt``, then ``last.pt``); ``form="any"`` takes the ONNX file, else the torch
    one. A relative path that does not exist here is looked up from the repository root (so ``models/loco``
    works from anywhere). A path with nothing usable is a ReasanError naming what was looked for."""
    if kind not in KIND_FILES or form not in FORMS:
        raise ValueError(f"kind must be one of {sorted(KIND_FILES)} and form one of {FORMS}")
    path = resolve_model_path(path)
    onnx_name, torch_name = KIND_FILES[kind]
    if path.is_file():
        return path
    if path.is_dir():
        onnx_file = path / onnx_name if (path / onnx_name).is_file() else None
        torch_file = path / torch_name if (path / torch_name).is_file() else _run_checkpoint(path, kind)
        order = {"onnx": (onnx_file,), "torch": (torch_file,), "any": (onnx_file, torch_file)}[form]
        for file in order:
            if file is not None:
                return file
    wanted = {"onnx": onnx_name, "torch": f"{torch_name} or a run's checkpoints",
              "any": f"{onnx_name}, {torch_name} or a run's checkpoints"}[form]
    raise ReasanError(f"{kind} model {str(path)!r} not found (looked for {wanted}); give an exported folder, "
                      f"a run folder or the file itself")


def policy_checkpoints(run: str | Path) -> list[Path]:
    """The model_<it>.pt files of a policy training run folder, lowest iteration first."""
    found = [(int(m.group(1)), p) for p in Path(run).glob("model_*.pt") if (m := _CKPT.fullmatch(p.name))]
    return [p for _, p in sorted(found)]


def _run_checkpoint(folder: Path, kind: str) -> Path | None:
    if kind in RUN_CHECKPOINTS:
        return next((folder / n for n in RUN_CHECKPOINTS[kind] if (folder / n).is_file()), None)
    found = policy_checkpoints(folder)
    return found[-1] if found else None


# -- fingerprints and lineage ---------------------------------------------------------------------------
def sha256_file(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def model_metadata(file: str | Path) -> dict:
    """What a model file records about itself: the ONNX metadata of an ``.onnx`` file, the ``infos`` of
    a checkpoint or ``policy.pt`` (reading a ``.pt`` needs torch, imported only then)."""
    file = Path(file)
    if file.suffix == ".onnx":
        return onnx_metadata(file)
    import torch

    try:
        ckpt = torch.load(file, map_location="cpu", weights_only=False)
    except Exception as err:
        raise ReasanError(f"cannot read {str(file)!r} ({type(err).__name__}); is it a reasan checkpoint?") from None
    infos = dict(ckpt.get("infos") or ckpt.get("metadata") or {}) if isinstance(ckpt, dict) else {}
    if isinstance(ckpt, dict) and "iter" in ckpt:
        infos.setdefault("iteration", int(ckpt["iter"]))
    return infos


def module_fingerprint(path: str | Path | None) -> dict:
    """{path, file, sha256, task, iteration} of a model given as a file or a folder (resolve_model_file);
    a path with no model gives {"path": ..., "sha256": None}."""
    if path is None:
        return {"path": None, "sha256": None}
    try:
        file = resolve_model_file(path)
    except ReasanError:
        return {"path": str(path), "sha256": None}
    try:
        meta = model_metadata(file)
    except ReasanError:  # a foreign file: the hash still identifies it
        meta = {}
    return {"path": str(path), "file": str(file), "sha256": sha256_file(file), "task": meta.get("task"),
            "iteration": meta.get("iteration")}
