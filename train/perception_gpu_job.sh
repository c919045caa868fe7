#!/usr/bin/env bash
# The device call that trains the shipped perception weights (see docs/perception.md): install the wheels
# that the GPU machine lacks, generate data on all CPU cores, then train + calibrate the segmenter and the
# completer in two processes side by side on the one GPU (neither keeps the card busy alone), and (while the
# CPUs generate data) measure the GPU's inference speed. Everything lands in $OUT (weights/, eval_gpu/,
# job*.log). Arguments go to every train/perception_train.py process (e.g. --resume assets/weights to continue
# from the shipped weights, time budgets). Run from the repository root with carry [".whl"] after
# /work/shared/tools/gpu-wheels.sh embreex.
set -uo pipefail
source eval/device_env.sh
nvidia-smi -L; nproc
filter() { grep --line-buffered -v -i -e "warp" -e "^WARNING" -e "^$" -e "unstable"; }
XLA_PYTHON_CLIENT_PREALLOCATE=false python3 eval/perception.py --speed-only --random-weights \
  --out "$OUT/eval_gpu" > "$OUT/speed.log" 2>&1 &
train() {  # train <part> <log>
  python3 train/perception_train.py --recipe full --workers "$(nproc)" --data-dir /tmp/pdata \
    --out "$OUT/weights" --parts "$1" "${@:3}" 2>&1 | filter > "$OUT/$2"
}
train data job_data.log "$@"
tail -3 "$OUT/job_data.log"
wait  # the speed measurement, so that it does not share the GPU with training
XLA_PYTHON_CLIENT_PREALLOCATE=false train segmentation job_seg.log "$@" &
XLA_PYTHON_CLIENT_PREALLOCATE=false train completion job_comp.log "$@" &
wait
tail -n 4 "$OUT/job_seg.log" "$OUT/job_comp.log"
filter < "$OUT/speed.log" | tail -12
