"""What every CLI does with its outputs: paths checked before the work, strict JSON, model fingerprints."""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import math
from pathlib import Path

from reasan.artifacts import sha256_file
from reasan.errors import ReasanError


def add_version(parser: argparse.ArgumentParser) -> None:
    try:
        version = importlib.metadata.version("reasan")
    except importlib.metadata.PackageNotFoundError:
        version = "unknown (not installed)"
    parser.add_argument("--version", action="version", version=f"%(prog)s {version}")


def check_output(path: Path | None, suffix: str, flag: str) -> Path | None:
    """Before any work: ``path`` must end in ``suffix`` and be writable (tried: created and removed, or opened for
    appending); of its folders at most the last may be missing (made now, and said), so that a typo makes no tree."""
    if path is None:
        return None
    path = Path(path)
    if path.suffix.lower() != suffix:
        raise ReasanError(f"{flag} {str(path)!r} must be a {suffix} file")
    if path.is_dir():
        raise ReasanError(f"{flag} {str(path)!r} is a folder; give a {suffix} file")
    parent = path.parent
    missing = next((folder for folder in reversed((parent, *parent.parents)) if not folder.is_dir()), None)
    if missing is not None and missing.exists():
        raise ReasanError(f"{flag} {str(path)!r}: {str(missing)!r} is a file, not a folder")
    if missing is not None and missing != parent:
        raise ReasanError(f"{flag} {str(path)!r}: folder {str(missing)!r} does not exist; create it first "
                          f"(at most the file's own folder is made)")
    try:
        if missing is not None:
            parent.mkdir()
        _try_writing(path)
    except OSError as err:
        if missing is not None and parent.is_dir() and not any(parent.iterdir()):
            parent.rmdir()
        raise ReasanError(f"{flag} {str(path)!r} cannot be written ({err.strerror or err}); give a path in a folder "
                          f"you can write to") from None
    if missing is not None:
        print(f"made folder {parent} for {flag}")
    return path


def _try_writing(path: Path) -> None:
    if path.exists():
        with open(path, "ab"):  # appending nothing: the file stays as it is
            return
    with open(path, "xb"):
        pass
    path.unlink()


def check_positive(**values) -> None:
    """Each keyword (flag name with '_' for '-') must be None or at least 1 (ints) / above 0 (floats)."""
    for name, value in values.items():
        if value is None:
            continue
        flag = "--" + name.replace("_", "-")
        if isinstance(value, int) and value < 1:
            raise ReasanError(f"{flag} must be at least 1, got {value}")
        if isinstance(value, float) and not value > 0.0:
            raise ReasanError(f"{flag} must be positive, got {value}")


def strict(obj):
    """``obj`` with every non-finite float replaced by None, so that the JSON is valid (no bare NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: Path, obj) -> None:
    Path(path).write_text(json.dumps(strict(obj), indent=2, allow_nan=False) + "\n")


def sha256(path: Path) -> str | None:
    """reasan.artifacts.sha256_file, or None for a path that is not a file."""
    return sha256_file(path) if Path(path).is_file() else None


def model_record(path: Path | None) -> dict | None:
    """{path, sha256} of a model given as a file or a folder (every file of the folder hashed)."""
    if path is None:
        return None
    path = Path(path)
    if path.is_dir():
        return {"path": str(path), "files": {p.name: sha256(p) for p in sorted(path.iterdir()) if p.is_file()}}
    return {"path": str(path), "sha256": sha256(path)}
