"""int8 copies of exported policies for the robot's CPU.

Batch-1 inference of the 256-unit LSTM policies is bound by reading their weights (2.4-3.1 MB each in
float32) rather than by arithmetic, so ONNX Runtime's dynamic quantisation (int8 weights, per output channel;
activations quantised on the fly) of the LSTM and the MLP layers runs them about a third faster on one core
(docs/performance.md). The weights use 7 of the 8 bits (``reduce_range``): AVX2 CPUs without VNNI sum pairs of
u8 x s8 products in 16 bits, which saturate with full-range weights; on the shipped policies that made the
int8 actions 6-15x further from the float ones. The copy, ``policy_int8.onnx``, keeps the float model's
metadata plus its precision and the sha256 of the float graph it came from (the lineage checks accept either).

The export checks the copy against the float graph over a rollout of random observations, relative to the
action range. Its bound is loose (it catches a broken quantisation, not a subtle drift); the closed-loop
evaluations in docs/performance.md are what show the int8 policies behave as the float ones.
"""

from __future__ import annotations

import json
import logging
import tempfile
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
from onnxruntime.quantization import QuantType, quantize_dynamic

from reasan.artifacts import METADATA_KEY, POLICY_FILE, POLICY_INT8_FILE, session_metadata, sha256_file
from reasan.errors import ReasanError
from reasan.interface import STATE_INPUTS

INT8_OPS = ("MatMul", "Gemm", "LSTM")
INT8_FALLBACK_OPS = ("MatMul", "Gemm")
"""Tried when the full set fails the check: some trained LSTMs lose too much to int8 weights (a nav policy here: 34 %
of the action range with its LSTM quantised, 4 % without), and their MLP and ray layers still gain."""
INT8_OP_SETS = (INT8_OPS, INT8_FALLBACK_OPS)
"""The operator sets add_int8 tries, in order."""
INT8_TOLERANCE = 0.1
"""Max abs action difference allowed between the int8 and the float graph over the random-input rollout, as a
fraction of the float graph's largest abs action there (shipped policies: 2-6 %; small random-weight test
policies up to 6 %; a broken quantisation: the whole range)."""


def quantize_policy(float_path: Path, out_path: Path, ops: tuple[str, ...] = INT8_OPS) -> None:
    """Write the int8 copy of the exported policy ``float_path`` to ``out_path`` with the reasan metadata entry;
    ``ops`` are the ONNX operator types whose weights become int8."""
    float_path, out_path = Path(float_path), Path(out_path)
    metadata = session_metadata(ort.InferenceSession(str(float_path), providers=["CPUExecutionProvider"]))
    if not metadata:
        raise ReasanError(f"{str(float_path)!r} has no reasan metadata; export it with reasan-export")
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / out_path.name
        logging.disable(logging.WARNING)  # the quantiser logs advice on image models' pre-processing to the root logger
        try:
            quantize_dynamic(str(float_path), str(raw), op_types_to_quantize=list(ops),
                             weight_type=QuantType.QInt8, per_channel=True, reduce_range=True)
        finally:
            logging.disable(logging.NOTSET)
        proto = onnx.load(str(raw))
    del proto.metadata_props[:]  # the quantiser copies the float model's entries; ours is rewritten below
    entry = proto.metadata_props.add()
    entry.key = METADATA_KEY
    entry.value = json.dumps({**metadata, "precision": "int8", "quantized_ops": list(ops),
                              "quantized_from_sha256": sha256_file(float_path)})
    onnx.save(proto, str(out_path))


def int8_rollout_error(float_path: Path, int8_path: Path, steps: int = 50, batch: int = 4, seed: int = 0) -> float:
    """Max abs action difference between two exported graphs of one policy over ``steps`` recurrent steps on the
    same random observations (uniform in [-1, 1]; rays in [0, 1]), each from a zero LSTM state, relative to the
    largest abs action of the first graph (policies differ in their action scales)."""
    sessions = [ort.InferenceSession(str(p), providers=["CPUExecutionProvider"]) for p in (float_path, int8_path)]
    inputs = {i.name: int(i.shape[-1]) for i in sessions[0].get_inputs() if i.name not in STATE_INPUTS}
    h_shape = next(i.shape for i in sessions[0].get_inputs() if i.name == STATE_INPUTS[0])
    states = [[np.zeros((h_shape[0], batch, h_shape[2]), np.float32)] * 2 for _ in sessions]
    rng = np.random.default_rng(seed)
    worst = largest = 0.0
    for _ in range(steps):
        feeds = {name: rng.uniform(0.0 if name == "ray_obs" else -1.0, 1.0, (batch, size)).astype(np.float32)
                 for name, size in inputs.items()}
        actions = []
        for session, state in zip(sessions, states):
            a, state[0], state[1] = session.run(None, {**feeds, STATE_INPUTS[0]: state[0], STATE_INPUTS[1]: state[1]})
            actions.append(a)
        worst = max(worst, float(np.abs(actions[0] - actions[1]).max()))
        largest = max(largest, float(np.abs(actions[0]).max()))
    return worst / max(largest, 1e-6)


def add_int8(folder: Path, tolerance: float = INT8_TOLERANCE) -> float:
    """Write ``folder``/policy_int8.onnx from ``folder``/policy.onnx, with every INT8_OPS weight in int8 or, where
    that fails the check, the INT8_FALLBACK_OPS ones; returns the relative rollout error (int8_rollout_error).
    Nothing is written when both exceed ``tolerance``."""
    folder = Path(folder)
    float_path = folder / POLICY_FILE
    if not float_path.is_file():
        raise ReasanError(f"{str(folder)!r} has no {POLICY_FILE} to quantise; export the policy with reasan-export "
                          f"first")
    errors = []
    with tempfile.TemporaryDirectory(dir=folder, prefix=".int8-") as tmp:  # same file system: an atomic rename
        staged = Path(tmp) / POLICY_INT8_FILE
        for ops in INT8_OP_SETS:
            quantize_policy(float_path, staged, ops)
            errors.append(int8_rollout_error(float_path, staged))
            if errors[-1] <= tolerance:
                staged.replace(folder / POLICY_INT8_FILE)
                return errors[-1]
    tried = " and ".join(f"{100 * e:.1f} % ({'+'.join(ops)})" for e, ops in zip(errors, INT8_OP_SETS))
    raise ReasanError(f"the int8 graph's actions differ from the float one's by {tried} > {100 * tolerance:g} % of "
                      f"their range over a random rollout; {POLICY_INT8_FILE} not written")
