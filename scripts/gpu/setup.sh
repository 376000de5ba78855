#!/usr/bin/env bash
# Install the carried wheels (.whlM) into /tmp/site once per device machine; source it to get PYTHONPATH.
# Usage on the device: source scripts/gpu/setup.sh
if [ ! -f /tmp/site/.reasan-installed ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site .whlM/*.whl \
    && touch /tmp/site/.reasan-installed || { echo "installing .whlM failed (was .whlM carried?)"; return 1 2>/dev/null || exit 1; }
fi
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
