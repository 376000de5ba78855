"""Where the shipped models live, and how model paths in configs are found.

The models are package data: in a checkout ``reasan/models`` is a link to the repository's ``models/``; a wheel
carries the folders of the default chain (loco, shield, nav, estimator) in ``reasan/models`` (pyproject.toml,
package-data; README, Shipped models)."""

from __future__ import annotations

from pathlib import Path

MODELS_DIR = (Path(__file__).resolve().parent / "models").resolve()
WHEEL_MODELS = ("loco", "shield", "nav", "estimator")
"""The model folders a wheel carries: what every command runs by default; the alternative estimators
(estimator-main, estimator-fast) are in the repository's models/."""


def resolve_model_path(path: str | Path) -> Path:
    """A relative path as given when it exists from the working directory; else one under ``models/`` from the
    shipped models (so configs can say "models/loco" wherever the command runs, from a checkout or a wheel)."""
    path = Path(path)
    if path.is_absolute() or path.exists() or path.parts[:1] != ("models",):
        return path
    shipped = MODELS_DIR.joinpath(*path.parts[1:])
    return shipped if shipped.exists() else path

