#!/usr/bin/env bash
# One GPU job of a chunked training run (see docs/training-log.md).
# Usage on the device: [BACKEND=cpu|warp] bash scripts/gpu/train.sh TASK MINUTES NUM_ENVS [RESUME_CKPT] [extra args...]
# Installs the carried wheels (scripts/gpu/setup.sh), falls back to the cpu backend when warp is unusable, trains with the learner on CUDA and writes
# the latest checkpoint, the TensorBoard events and the log to $OUT, then prints a short table.
set -uo pipefail
task=$1; minutes=$2; num_envs=$3; resume=${4:-}; shift 4 || shift $#
out=${OUT:-/tmp/out}
mkdir -p "$out"
source scripts/gpu/setup.sh || exit 1
if [ "${BACKEND:-cpu}" = warp ] && ! python3 -c "import warp, mujoco_warp; warp.init(); assert warp.is_cuda_available()" >/dev/null 2>&1; then
  echo "warp/mujoco_warp unusable here; falling back to the cpu backend"; BACKEND=cpu
fi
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
