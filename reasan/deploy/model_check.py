"""Whether a model file fits the slot it is plugged into, from what the file records about itself, before anything
is built from it: its task family, input sizes and action count against reasan.interface and, where it records
them, its joint order (reasan.robots.go2), observation layout and ray layout. A mismatch is a one-line
ReasanError naming the file, what it has, what the slot needs and the fix.

ONNX files need no torch, so the robot-side runtime (reasan.deploy.pipeline) runs the family and ray checks from
here too; a ``.pt`` (checkpoint or exported policy.pt) is read with torch. Checkpoints record the layouts in their
infos (those written before this did, only their family and observation sizes), an exported policy.pt also in
the export.json beside it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from reasan.artifacts import model_metadata, onnx_session, resolve_model_file, session_metadata
from reasan.deploy.metadata import ROBOT_METADATA
from reasan.errors import ReasanError
from reasan.interface import COMMAND_DIM, LOCO_NUM_ACTIONS, LOCO_OBS_DIM, NUM_RAYS, PROPRIO_LAYOUTS, STATE_INPUTS

FAMILY_INPUTS = {
    "loco": {"obs": LOCO_OBS_DIM},
    **{family: {"proprio_obs": sum(size for _, size, _ in layout), "ray_obs": NUM_RAYS}
       for family, layout in PROPRIO_LAYOUTS.items()},
}
"""Per task family: the exported policy's inputs and their sizes."""
FAMILY_ACTIONS = {"loco": LOCO_NUM_ACTIONS, "shield": COMMAND_DIM, "nav": COMMAND_DIM}
CHECKPOINT_INPUTS = {"actor": "obs", "proprio": "proprio_obs", "rays": "ray_obs"}
"""Checkpoint actor observation group -> the exported input it becomes (the ONNX wrappers of reasan.policies)."""
EXPORT_SUMMARY = "export.json"
RECORDED_LAYOUTS = {
    "loco": {"joint_names": "the joint order of reasan.robots.go2.JOINT_NAMES",
             "obs_layout": "reasan.interface.LOCO_OBS_LAYOUT"},
    "shield": {"proprio_layout": "reasan.interface.SHIELD_PROPRIO_LAYOUT", "ray_layout": "the fan of reasan.interface"},
    "nav": {"proprio_layout": "reasan.interface.NAV_PROPRIO_LAYOUT", "ray_layout": "the fan of reasan.interface"},
}
"""Per family: the metadata a model may record that must equal this version's export (reasan.deploy.metadata)."""
RAY_LAYOUT_KEYS = ("num_rays", "first_angle_deg", "step_deg", "clip_m", "normalization_m")
"""The ray_layout entries that change what the rays mean (the others are descriptions)."""
FIX = {
    "loco": "retrain the loco policy with this version of reasan (reasan-train loco, then reasan-export)",
    "shield": "retrain the shield with this version of reasan (reasan-train shield, then reasan-export)",
    "nav": "retrain the nav policy with this version of reasan (reasan-train nav, then reasan-export)",
}


@dataclass(frozen=True)
class ModelRecord:
    """What a model file says about itself."""

    file: Path
    family: str | None
    input_dims: dict[str, int]
    """Exported input name (obs; proprio_obs, ray_obs) -> size."""
    num_actions: int | None
    metadata: dict
    """The ONNX metadata, or a checkpoint's infos (with the export.json beside an exported policy.pt)."""


def read_record(file: str | Path) -> ModelRecord:
    """The family, input sizes, action count and metadata of an ``.onnx`` or ``.pt`` model file."""
    file = Path(file)
    if file.suffix == ".onnx":
        session = onnx_session(file)
        meta = session_metadata(session)
        inputs = {i.name: int(i.shape[-1]) for i in session.get_inputs() if i.name not in STATE_INPUTS}
        actions = meta.get("num_actions", session.get_outputs()[0].shape[-1])
        return ModelRecord(file, meta.get("family"), inputs, int(actions) if isinstance(actions, int) else None, meta)
    meta = model_metadata(file)
    summary = file.with_name(EXPORT_SUMMARY)
    if file.name == "policy.pt" and summary.is_file():  # reasan-export wrote both from one checkpoint
        try:
            meta = {**json.loads(summary.read_text()), **meta}
        except (OSError, json.JSONDecodeError):
            pass  # a damaged summary: the checkpoint's own facts still get checked
    dims = meta.get("obs_dims") or {}
    inputs = {CHECKPOINT_INPUTS[group]: int(size) for group, size in dims.items() if group in CHECKPOINT_INPUTS}
    actions = meta.get("num_actions")
    return ModelRecord(file, meta.get("family"), inputs, None if actions is None else int(actions), meta)


def check_family(got: str | None, family: str, file: Path, slot: str) -> None:
    """Raise unless the model's family is ``family``; ``slot`` names where it is plugged in."""
    if got == family:
        return
    what = f"a {got!r} model" if got else "not a reasan model (no task family recorded)"
    raise ReasanError(f"{str(file)!r} is {what}; {slot} needs a {family!r} model (an exported folder such as "
                      f"models/{family}, or a reasan-train {family} run)")


def check_ray_count(input_dims: dict[str, int], family: str, file: Path, slot: str) -> None:
    """Raise unless the model's ray input takes the NUM_RAYS rays of the fan."""
    got = input_dims.get("ray_obs")
    if got != NUM_RAYS:
        raise ReasanError(f"{family} model {str(file)!r} takes {got} rays (input ray_obs) but {slot} gives "
                          f"{NUM_RAYS} (reasan.interface.NUM_RAYS); {FIX[family]}")


def check_record(record: ModelRecord, family: str, slot: str) -> None:
    """Every check of this module on a read record: family, inputs, actions, recorded layouts."""
    file = record.file
    check_family(record.family, family, file, slot)
    want = FAMILY_INPUTS[family]
    if "ray_obs" in want:
        check_ray_count(record.input_dims, family, file, slot)
    if record.input_dims != want:
        raise ReasanError(f"{family} model {str(file)!r} takes inputs {_sizes(record.input_dims)} but {slot} gives "
                          f"{_sizes(want)} (reasan.interface); {FIX[family]}")
    if record.num_actions is not None and record.num_actions != FAMILY_ACTIONS[family]:
        raise ReasanError(f"{family} model {str(file)!r} outputs {record.num_actions} actions but {slot} needs "
                          f"{FAMILY_ACTIONS[family]}; {FIX[family]}")
    ours = interface_record(family)
    for key, source in RECORDED_LAYOUTS[family].items():
        got, want = record.metadata.get(key), ours[key]
        if key == "ray_layout" and isinstance(got, dict):
            got, want = {k: got.get(k) for k in RAY_LAYOUT_KEYS}, {k: want[k] for k in RAY_LAYOUT_KEYS}
        if got is not None and got != want:
            raise ReasanError(f"{family} model {str(file)!r} has {key} {_difference(got, want)} where {slot} needs "
                              f"{source}; {FIX[family]}")


def interface_record(family: str) -> dict:
    """This version's layouts of a family (RECORDED_LAYOUTS keys), as exports and checkpoints record them; {} for a
    family without any."""
    if family not in RECORDED_LAYOUTS:
        return {}
    ours = ROBOT_METADATA[family]()
    return {key: ours[key] for key in RECORDED_LAYOUTS[family]}


def check_model(path: str | Path, family: str, slot: str) -> Path:
    """The policy file ``path`` stands for (reasan.artifacts.resolve_model_file), checked to fit ``slot``."""
    file = resolve_model_file(path, "policy")
    check_record(read_record(file), family, slot)
    return file


def _sizes(dims: dict[str, int]) -> str:
    return ", ".join(f"{name} {size}" for name, size in dims.items()) or "none"


def _difference(got, ours) -> str:
    """The first entry where two lists (or dicts) differ, e.g. "entry 0 'FR_hip_joint' (expected 'FL_hip_joint')"."""
    if isinstance(got, dict) and isinstance(ours, dict):
        key = next(k for k in ours if got.get(k) != ours[k])
        return f"{key} {got.get(key)!r} (expected {ours[key]!r})"
    if not isinstance(got, list):
        return f"{got!r} (expected {ours!r})"
    for i, (a, b) in enumerate(zip(got, ours)):
        if a != b:
            return f"entry {i} {_short(a)} (expected {_short(b)})"
    return f"{len(got)} entries (expected {len(ours)})"


def _short(entry) -> str:
    if isinstance(entry, dict) and {"name", "size", "scale"} <= set(entry):
        return f"{entry['name']!r} size {entry['size']} scale {entry['scale']}"
    return repr(entry)
