"""Every shipped model under models/: its ONNX matches its torch weights, and its card says how it was made."""

import json
from pathlib import Path

import pytest

from reasan.policies.export import PARITY_TOLERANCE, rollout_parity
from reasan.policies.runners import build_actor

MODELS = Path(__file__).resolve().parents[2] / "models"
SHIPPED = sorted(p for p in MODELS.glob("*") if (p / "policy.onnx").is_file())
CARD_KEYS = {"module", "task", "date", "iterations", "env_steps", "trained_on", "training_minutes", "gpu_minutes",
             "evaluation", "config", "interface"}


@pytest.mark.skipif(not SHIPPED, reason="no shipped models yet")
@pytest.mark.parametrize("model_dir", SHIPPED, ids=lambda p: p.name)
def test_shipped_onnx_matches_weights_and_has_card(model_dir):
    import torch

    weights = torch.load(model_dir / "policy.pt", map_location="cpu", weights_only=False)
    actor = build_actor(weights["infos"], weights["actor_state_dict"])
    error = rollout_parity(actor, model_dir / "policy.onnx")
    assert error <= PARITY_TOLERANCE
    card = json.loads((model_dir / "card.json").read_text())
    assert CARD_KEYS <= set(card)
    assert card["iterations"] == weights["iter"] + 1


@pytest.mark.skipif(not SHIPPED, reason="no shipped models yet")
@pytest.mark.parametrize("model_dir", SHIPPED, ids=lambda p: p.name)
def test_shipped_int8_copy_is_of_this_float_graph(model_dir):
    """The pipeline's default graph: quantised from the policy.onnx beside it, close to it, and on the card."""
    from reasan.artifacts import POLICY_INT8_FILE, onnx_metadata, sha256_file
    from reasan.policies.quantize import INT8_TOLERANCE, int8_rollout_error

    int8 = model_dir / POLICY_INT8_FILE
    assert onnx_metadata(int8)["quantized_from_sha256"] == sha256_file(model_dir / "policy.onnx")
    assert int8_rollout_error(model_dir / "policy.onnx", int8) <= INT8_TOLERANCE
    assert "int8" in json.loads((model_dir / "card.json").read_text())


ESTIMATORS = sorted(p for p in MODELS.glob("*") if (p / "estimator.onnx").is_file())
ESTIMATOR_CARD_KEYS = {"module", "variant", "date", "epochs", "trained_on", "training_minutes", "gpu_minutes",
                       "val_conservative_loss", "evaluation"}


@pytest.mark.skipif(not ESTIMATORS, reason="no shipped estimators yet")
@pytest.mark.parametrize("model_dir", ESTIMATORS, ids=lambda p: p.name)
def test_shipped_estimator_onnx_matches_weights_and_has_card(model_dir):
    import torch

    from reasan.estimator.export import PARITY_TOLERANCE as ESTIMATOR_TOLERANCE, onnx_parity, step_parity
    from reasan.estimator.model import build_estimator

    weights = torch.load(model_dir / "estimator.pt", map_location="cpu", weights_only=True)
    model = build_estimator(weights["variant"])
    model.load_state_dict(weights["model"])
    assert onnx_parity(model, model_dir / "estimator.onnx") <= ESTIMATOR_TOLERANCE
    step = model_dir / "estimator_step.onnx"
    if model_dir.name == "estimator":  # the pipeline's default runs the one-tick graph
        assert step.is_file()
    if step.is_file():
        assert step_parity(model, step) <= ESTIMATOR_TOLERANCE
    card = json.loads((model_dir / "card.json").read_text())
    assert ESTIMATOR_CARD_KEYS <= set(card) and card["variant"] == weights["variant"]
