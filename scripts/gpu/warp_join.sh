#!/usr/bin/env bash
# Bring warp-lang to the device in two back-to-back jobs (the wheel exceeds one upload; see
# scripts/gpu/pack_warp.py).
#   bash scripts/gpu/warp_join.sh stage     # job 1, carries .whlA: keeps half 1 in /tmp/chunks
#   bash scripts/gpu/warp_join.sh install   # job 2, carries .whlB: joins, checks sha256, installs to /tmp/site
set -euo pipefail
case "$1" in
  stage)
    mkdir -p /tmp/chunks && cp .whlA/warp.part0 .whlA/warp.sha256 /tmp/chunks/ && echo "warp half 1 staged" ;;
  install)
    if python3 -c "import sys; sys.path.insert(0, '/tmp/site'); import warp" 2>/dev/null; then echo "warp already installed"; exit 0; fi
    [ -f /tmp/chunks/warp.part0 ] || { echo "warp half 1 is gone: the machine was replaced; run the stage job again"; exit 3; }
    name=$(awk '{print $2}' /tmp/chunks/warp.sha256)
    cat /tmp/chunks/warp.part0 .whlB/warp.part1 > "/tmp/chunks/$name"
    (cd /tmp/chunks && sha256sum -c warp.sha256)
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site "/tmp/chunks/$name"
    echo "warp installed" ;;
  *) echo "usage: warp_join.sh stage|install"; exit 2 ;;
esac
