"""A built wheel carries the default chain's models: installed apart from the checkout and run from another folder,
``reasan-play walk`` walks the shipped loco policy."""

from __future__ import annotations

import importlib.metadata
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from reasan.paths import MODELS_DIR, WHEEL_MODELS

REPO = Path(__file__).resolve().parents[1]


def _setuptools_can_build() -> bool:
    """Whether this environment can build without fetching setuptools (pyproject: setuptools>=69, wheel)."""
    try:
        major = int(importlib.metadata.version("setuptools").split(".")[0])
        importlib.metadata.version("wheel")
    except importlib.metadata.PackageNotFoundError:
        return False
    return major >= 69


def _source_copy(dest: Path) -> Path:
    """The files a build reads (so that the build leaves nothing in the checkout): pyproject, README, the package
    with its models link, and the shipped folders the wheel takes."""
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, dest / name)
    shutil.copytree(REPO / "reasan", dest / "reasan", symlinks=True, ignore=shutil.ignore_patterns("__pycache__"))
    for module in WHEEL_MODELS:
        shutil.copytree(MODELS_DIR / module, dest / "models" / module)
    return dest


def _run(cmd: list[str], **kwargs) -> subprocess.CompletedProcess:
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, **kwargs)
    assert out.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{out.stdout[-2000:]}\n{out.stderr[-3000:]}"
    return out


def test_installed_wheel_walks_the_shipped_loco_from_another_folder(tmp_path):
    src, dist, site, elsewhere = (tmp_path / n for n in ("src", "dist", "site", "elsewhere"))
    for folder in (src, elsewhere):
        folder.mkdir()
    offline = ["--no-build-isolation"] if _setuptools_can_build() else []  # else pip fetches setuptools, as a user's
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), *offline, str(_source_copy(src))])
    wheel = next(dist.glob("reasan-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    for module in WHEEL_MODELS:
        assert f"reasan/models/{module}/card.json" in names, f"the wheel lacks models/{module}"
    assert not any(n.startswith("reasan/models/estimator-main/") for n in names), "the wheel carries the alternatives"

    # Installed apart (torch and the rest from this environment), run where no models/ folder is.
    _run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)])
    env = {**os.environ, "PYTHONPATH": str(site), "OMP_NUM_THREADS": "1"}
    where = _run([sys.executable, "-c", "import reasan.paths as p; print(p.MODELS_DIR)"], cwd=elsewhere, env=env)
    assert Path(where.stdout.strip()) == (site / "reasan" / "models").resolve()
    walk = _run([str(site / "bin" / "reasan-play"), "walk", "--quiet"], cwd=elsewhere, env=env)
    assert "forward 2.5" in walk.stdout and "falls:" in walk.stdout
