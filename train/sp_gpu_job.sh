#!/usr/bin/env bash
# The device call that trains the shipped SP weights (docs/success_prediction.md): install the wheels the GPU
# machine lacks (when needed), generate SP data with the full pipeline on all CPU cores, then train, calibrate
# and evaluate both networks on the GPU. Everything lands in $OUT (weights/, eval/, job.log). Run from the
# repository root with carry [".whl"]; extra arguments go to train/sp_train.py, e.g.
#   bash train/sp_gpu_job.sh --recipe full --data-budget-s 250 --train-seconds 75
set -uo pipefail
source eval/device_env.sh
nvidia-smi -L 2>/dev/null; nproc
filter() { grep --line-buffered -v -i -e "warp" -e "^WARNING" -e "^$" -e "unstable"; }
mkdir -p "$OUT"
XLA_PYTHON_CLIENT_MEM_FRACTION=0.7 python3 train/sp_train.py --workers "$(nproc)" --data-dir /tmp/spdata \
  --out "$OUT" "$@" 2>&1 | filter | tee "$OUT/job.log" | tail -40
