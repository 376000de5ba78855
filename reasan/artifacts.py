"""Reading exported model files: an ONNX Runtime session and the reasan metadata of an ``.onnx`` file,
with a one-line error for a file that is missing, corrupt or truncated (numpy + onnxruntime only, so the
robot-side runtime can use it)."""

from __future__ import annotations

import json
from pathlib import Path

import onnxruntime as ort

from reasan.errors import ReasanError

METADATA_KEY = "reasan"
"""Key of the JSON metadata entry in every exported model's ONNX metadata_props."""


def onnx_session(path: str | Path, options: ort.SessionOptions | None = None) -> ort.InferenceSession:
    """A CPU InferenceSession of ``path``; a file ONNX Runtime cannot read is a ReasanError naming it."""
    path = Path(path)
    if not path.is_file():
        raise ReasanError(f"ONNX model {str(path)!r} not found; export one with reasan-export RUN --out DIR")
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
