#!/usr/bin/env bash
# One GPU job that measures what docs/performance.md needs; run after scripts/gpu/warp_join.sh install.
# Usage on the device: bash scripts/gpu/bench.sh   (writes $OUT/bench.txt)
set -uo pipefail
out=${OUT:-/tmp/out}
mkdir -p "$out"
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
{
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
  python3 -m pytest -q tests/raycast/test_devices.py tests/sim/test_backends.py 2>&1 | tail -2
  python3 -m reasan.cli.bench sim --backend warp --num-envs 1024 4096 8192 --steps 50 --train-iterations 2
  python3 -m reasan.cli.bench sim --backend cpu --threads 16 --num-envs 4096 --steps 20 --train-iterations 1
  python3 -m reasan.cli.bench raycast --num-worlds 4096
} 2>&1 | grep -v "^Module\|^Warp\|^   " | tee "$out/bench.txt"
