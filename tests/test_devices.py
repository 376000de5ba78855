"""Device names and the one warp import: indexed devices, one-line errors, warp without its start-up banner."""

import subprocess
import sys

import pytest
import torch

from reasan.devices import torch_device, warp_device, warp_has_cpu
from reasan.errors import ReasanError


def test_cpu_and_bad_names():
    assert torch_device("cpu") == torch.device("cpu") and warp_device("cpu") == "cpu"
    with pytest.raises(ReasanError, match="unknown device 'bogus'"):
        torch_device("bogus")
    if not torch.cuda.is_available():
        with pytest.raises(ReasanError, match="torch sees no CUDA device; use --device cpu"):
            torch_device("cuda")
    else:
        assert torch_device("cuda").index is not None and warp_device("cuda").startswith("cuda:")


def test_warp_starts_without_banner_or_module_lines():
    pytest.importorskip("warp")
    if not warp_has_cpu():
        pytest.skip("this warp install has no CPU runtime (the subprocess casts on the CPU)")
    code = ("from reasan.devices import import_warp\n"
            "wp = import_warp()\n"
            "wp.init()\n"
            "import torch\n"
            "from reasan.raycast.fan import cast_fan\n"
            "z = torch.zeros\n"
            "cast_fan(z(1, 1, 3), z(1), z(1, 1, dtype=torch.int32), z(1, 1, 2), z(1, 1, 2) + 0.1, z(1, 1), "
            "z(1, 1) + 1, z(1, 1, 2))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    text = out.stdout + out.stderr
    assert "initialized" not in text and "Module reasan" not in text, text
    assert "Warp CUDA warning" not in text, text  # no driver on a CPU machine is expected, not news
