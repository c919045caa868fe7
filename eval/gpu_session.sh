#!/usr/bin/env bash
# One device call that (1) trains the shipped perception networks (train/perception_gpu_job.sh, time budgets
# shortened to fit one 10-minute call) and (2) runs the GPU benchmarks that fit in the rest of the call.
# Files come back at most 2 folders below $OUT and 16 MiB each, so weights are flattened and the completer's
# params are split (rejoin with `cat params.part.* > params.msgpack`). Run from the repository root with
# carry [".whl"] (see /work/shared/tools/gpu-wheels.sh embreex).
set -uo pipefail
export MUJOCO_GL=disable  # no GL context is needed; the image's EGL is unusable from the wheels
start=$(date +%s)
bash train/perception_gpu_job.sh --data-time-budget-s 90 --segmentation-seconds 70 --shape-seconds 75 \
  --uncertainty-seconds 20
mkdir -p "$OUT/seg" "$OUT/comp"
cp "$OUT"/weights/segmentation/packing/* "$OUT/seg/" 2>/dev/null
cp "$OUT"/weights/completion/packing/config.json "$OUT/comp/" 2>/dev/null
split -b 15M "$OUT"/weights/completion/packing/params.msgpack "$OUT/comp/params.part." 2>/dev/null
rm -rf "$OUT/weights" "$OUT/eval_gpu" "$OUT/speed.log"
export PYTHONPATH=/tmp/site:$PWD
left=$(( ${CALL_SECONDS:-560} - ($(date +%s) - start) ))
echo "== benchmarks with ${left}s left"
if [ "${BENCH_COSTS:-1}" = 1 ] && [ "$left" -gt 40 ]; then
  timeout $(( left * 6 / 10 )) python3 eval/bench_costs.py --throughput-grasps 10000 --throughput-samples 256 \
    --reference-fraction 0.1 --no-normals --repeats 3 --out "$OUT/bench_costs_gpu.json" 2>&1 | grep -v -i warp
fi
left=$(( ${CALL_SECONDS:-570} + 10 - ($(date +%s) - start) ))
if [ "${BENCH_ROBOT:-1}" = 1 ] && [ "$left" -gt 30 ]; then
  timeout "$left" python3 eval/bench_robot.py --motion-queries 5 --reference-pairs 24 \
    --out "$OUT/bench_robot_gpu.json" 2>&1 | grep -v -i warp
fi
ls -la "$OUT" "$OUT"/*
