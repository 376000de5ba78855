"""The package layering of docs/architecture.md, checked on the import graph (every import statement,
also those inside functions)."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "reasan"
TRAINING_SIDE = ("torch", "mujoco", "mujoco_warp", "warp", "rsl_rl", "tensordict", "onnx")
MDP_AND_ABOVE = ("reasan.tasks", "reasan.train", "reasan.eval", "reasan.policies", "reasan.cli", "reasan.deploy",
                 "reasan.estimator", "reasan.gym")


def imports_of(module_file: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(module_file.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return names


def modules(*packages: str) -> list[tuple[str, Path]]:
    found = []
    for p in sorted(PACKAGE.rglob("*.py")):
        name = ".".join(("reasan", *p.relative_to(PACKAGE).with_suffix("").parts)).removesuffix(".__init__")
        if any(name == pkg or name.startswith(pkg + ".") for pkg in packages):
            found.append((name, p))
    assert found, packages
    return found


def offending(names: set[str], prefixes: tuple[str, ...]) -> list[str]:
    return sorted(n for n in names if any(n == p or n.startswith(p + ".") for p in prefixes))


@pytest.mark.parametrize("name, path", modules("reasan.interface", "reasan.errors"))
def test_the_contract_imports_nothing_of_reasan(name, path):
    assert offending(imports_of(path), ("reasan", *TRAINING_SIDE)) == []


@pytest.mark.parametrize("name, path", modules("reasan.deploy", "reasan.artifacts", "reasan.robots"))
def test_the_runtime_knows_no_torch_simulator_or_trainer(name, path):
    forbidden = tuple(p for p in (*TRAINING_SIDE, *MDP_AND_ABOVE, "reasan.sim", "reasan.raycast", "reasan.scene")
                      if p != "reasan.deploy" or not name.startswith("reasan.deploy"))
    found = offending(imports_of(path), forbidden)
    if name in ("reasan.artifacts", "reasan.robots.go2.go2"):  # lazy: torch to read a .pt, mujoco to load the MJCF
        found = [n for n in found if n not in {"reasan.artifacts": ("torch",), "reasan.robots.go2.go2": ("mujoco",)}[name]]
    assert found == [], f"{name} imports {found}"


@pytest.mark.parametrize("name, path", modules("reasan.sim", "reasan.raycast", "reasan.scene", "reasan.geometry"))
def test_physics_and_geometry_know_no_mdp(name, path):
    assert offending(imports_of(path), MDP_AND_ABOVE) == []


@pytest.mark.parametrize("name, path", [m for m in modules("reasan") if not m[0].startswith("reasan.cli")])
def test_nothing_below_the_cli_knows_the_cli(name, path):
    assert offending(imports_of(path), ("reasan.cli",)) == []
