"""The int8 copy of an exported policy: what it records, the export's check, and `reasan-export --quantize`."""

from __future__ import annotations

import json
import shutil

import onnx
import onnxruntime as ort
import pytest

from reasan.artifacts import METADATA_KEY, sha256_file
from reasan.cli.export import main as export_main
from reasan.errors import ReasanError
from reasan.policies.quantize import (INT8_FALLBACK_OPS, INT8_TOLERANCE, add_int8, int8_rollout_error,
                                     quantize_policy)


def metadata(path) -> dict:
    return json.loads({p.key: p.value for p in onnx.load(str(path)).metadata_props}[METADATA_KEY])


def test_int8_copy_records_its_float_graph_and_quantises_the_lstm(exported):
    float_meta, int8_meta = metadata(exported / "policy.onnx"), metadata(exported / "policy_int8.onnx")
    assert int8_meta.pop("precision") == "int8" and int8_meta.pop("quantized_ops") == ["MatMul", "Gemm", "LSTM"]
    assert int8_meta.pop("quantized_from_sha256") == sha256_file(exported / "policy.onnx")
    assert int8_meta == float_meta
    ops = {node.op_type for node in onnx.load(str(exported / "policy_int8.onnx")).graph.node}
    assert "DynamicQuantizeLSTM" in ops and "LSTM" not in ops
    # same interface as the float graph
    graphs = [ort.InferenceSession(str(exported / name)) for name in ("policy.onnx", "policy_int8.onnx")]
    io = [[(v.name, v.shape) for v in (*g.get_inputs(), *g.get_outputs())] for g in graphs]
    assert io[0] == io[1]
    summary = json.loads((exported / "export.json").read_text())
    assert 0.0 < summary["int8_relative_error"] <= INT8_TOLERANCE
    assert summary["int8_relative_error"] == pytest.approx(int8_rollout_error(exported / "policy.onnx",
                                                                             exported / "policy_int8.onnx"))


def test_a_failed_check_writes_nothing(exported, tmp_path):
    folder = tmp_path / "loco"
    folder.mkdir()
    shutil.copy(exported / "policy.onnx", folder)
    with pytest.raises(ReasanError, match="int8 graph's actions differ from the float one's by .* policy_int8.onnx not written"):
        add_int8(folder, tolerance=-1.0)
    assert [p.name for p in folder.iterdir()] == ["policy.onnx"]


def test_quantize_cli_adds_the_int8_graph_to_an_older_export(exported, tmp_path, capsys, cli_error):
    folder = tmp_path / "loco"
    folder.mkdir()
    for name in ("policy.onnx", "policy.pt", "export.json"):
        shutil.copy(exported / name, folder)
    export_main(["--quantize", str(folder)])
    assert f"wrote {folder / 'policy_int8.onnx'}" in capsys.readouterr().out
    assert (folder / "policy_int8.onnx").read_bytes() == (exported / "policy_int8.onnx").read_bytes()  # deterministic
    assert "no policy.onnx to quantise" in cli_error(export_main, ["--quantize", str(tmp_path)])
    assert "drop RUN and --out" in cli_error(export_main, ["--quantize", str(folder), "--out", str(tmp_path / "x")])
    assert "give a run folder or checkpoint and --out DIR" in cli_error(export_main, [])


def test_an_lstm_that_fails_the_check_stays_in_float(exported, tmp_path):
    # the full int8 set first; where its error is over the tolerance, the MLP and ray layers alone
    folder = tmp_path / "nav"
    folder.mkdir()
    shutil.copy(exported / "policy.onnx", folder)
    full = json.loads((exported / "export.json").read_text())["int8_relative_error"]
    quantize_policy(folder / "policy.onnx", tmp_path / "mlp.onnx", INT8_FALLBACK_OPS)
    without_lstm = int8_rollout_error(folder / "policy.onnx", tmp_path / "mlp.onnx")
    assert without_lstm < full  # so a tolerance between the two takes the fallback
    error = add_int8(folder, tolerance=(full + without_lstm) / 2)
    assert error == pytest.approx(without_lstm)
    assert metadata(folder / "policy_int8.onnx")["quantized_ops"] == ["MatMul", "Gemm"]
    ops = {node.op_type for node in onnx.load(str(folder / "policy_int8.onnx")).graph.node}
    assert "LSTM" in ops and "DynamicQuantizeLSTM" not in ops
