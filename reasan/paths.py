"""Where the shipped models live, and how model paths in configs are found."""

from __future__ import annotations

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
MODELS_DIR = REPO_ROOT / "models"


def resolve_model_path(path: str | Path) -> Path:
    """A relative path as given when it exists from the working directory, else from the repository root
    (so configs can say "models/loco" wherever the command runs)."""
    path = Path(path)
    if path.is_absolute() or path.exists() or not (REPO_ROOT / path).exists():
        return path
    return REPO_ROOT / path
