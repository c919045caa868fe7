#!/usr/bin/env bash
# The device call that trains the shipped perception weights (see docs/perception.md): install the wheels
# that the GPU machine lacks, generate data on all CPU cores, train + calibrate on the GPU, and (while the
# CPUs generate data) measure the GPU's inference speed. Everything lands in $OUT (weights/, eval_gpu/,
# job.log). Run from the repository root with carry [".whl"] after /work/shared/tools/gpu-wheels.sh embreex.
set -uo pipefail
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl/*.whl || exit 1
export PYTHONPATH=/tmp/site:$PWD
nvidia-smi -L; nproc
filter() { grep --line-buffered -v -i -e "warp" -e "^WARNING" -e "^$" -e "unstable"; }
XLA_PYTHON_CLIENT_PREALLOCATE=false python3 eval/perception.py --speed-only --random-weights \
  --out "$OUT/eval_gpu" > "$OUT/speed.log" 2>&1 &
XLA_PYTHON_CLIENT_MEM_FRACTION=0.7 python3 train/perception_train.py --recipe full --workers "$(nproc)" \
  --data-dir /tmp/pdata --out "$OUT/weights" "$@" 2>&1 | filter | tee "$OUT/job.log" | tail -30
wait
filter < "$OUT/speed.log" | tail -12
