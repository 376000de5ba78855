#!/usr/bin/env bash
# One GPU job of a chunked training run (see docs/training-log.md).
# Usage on the device: [BACKEND=cpu|warp] bash scripts/gpu/train.sh TASK MINUTES NUM_ENVS [RESUME_CKPT] [extra args...]
# Installs the carried wheels (.whlM) once per machine, trains with the learner on CUDA and writes
# the latest checkpoint, the TensorBoard events and the log to $OUT, then prints a short table.
set -uo pipefail
task=$1; minutes=$2; num_envs=$3; resume=${4:-}; shift 4 || shift $#
out=${OUT:-/tmp/out}
mkdir -p "$out"
if [ ! -f /tmp/site/.reasan-installed ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site .whlM/*.whl \
    && touch /tmp/site/.reasan-installed || exit 1
fi
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
run=/tmp/run-$task
resume_arg=()
[ -n "$resume" ] && resume_arg=(--resume "$resume")
python3 -m reasan.cli.train "$task" --device cuda --backend "${BACKEND:-cpu}" --num-envs "$num_envs" --minutes "$minutes" \
  --max-iterations 100000 --run-dir "$run" "${resume_arg[@]}" "$@" 2>&1 | grep -v "^\s\|^Actor\|^Critic\|^)\|^-" | tee "$out/train.log"
latest=$(ls -t "$run"/model_*.pt | head -1)
cp "$latest" "$out/"
cp "$run"/events.out.tfevents.* "$out/" 2>/dev/null
echo "== summary =="
grep "^it " "$out/train.log" | awk 'NR==1 || NR%20==0' | tail -12
echo "latest checkpoint: $(basename "$latest")"
