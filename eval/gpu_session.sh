#!/usr/bin/env bash
# One device call (at most 10 minutes) running the stages named in $STAGES, in order, each within the time
# left of the call (CALL_SECONDS, default 570):
#   perception  train the shipped perception networks (train/perception_gpu_job.sh; budgets DATA_S, SEG_S,
#               SHAPE_S, UNC_S seconds; the segmenter trains beside the completer, so SEG_S ~ SHAPE_S + UNC_S;
#               PERCEPTION_RESUME=assets/weights continues from the shipped weights; PERCEPTION_ARGS adds
#               arguments of train/perception_train.py, e.g. "--shape-steps 100000") -> $OUT/seg, $OUT/comp
#   completion  the completer alone, resumed from the shipped weights (the shipped segmenter stays): data for
#               DATA_S seconds, then one training process per variant of $COMPLETION_VARIANTS side by side on the
#               one GPU, each "coverage weight:shape batch size" (default "1:32"; train/perception_train.py
#               --coverage-weight, --shape-batch-size), shape for SHAPE_S and uncertainty for UNC_S seconds
#               (COMPLETION_ARGS adds arguments; COMPLETION_RECIPE=tiny dry-runs the stage on a CPU)
#               -> $OUT/comp_<i> (config + params, i = the variant's index), $OUT/completion_meta.tar.gz (logs,
#               training reports and best.txt: the variant with the lowest validation Chamfer distance);
#               the weights stay under /tmp/completion_<i> on the warm machine, and COMPLETER_INSTALL=best (or an
#               index) installs one as assets/weights/completion/default for the later stages of this call or of
#               a later call on the same machine (the sp stage then trains on its completions)
#   sp          generate SP data with the shipped perception weights and train both SP networks
#               (train/sp_train.py --recipe $SP_RECIPE, default full; SP_DATA_S, SP_TRAIN_S, SP_TEST_DATA;
#               SP_ARGS adds arguments, e.g. "--grasp-label antipodal --networks grasp")
#               -> $OUT/spg, $OUT/spp params, $OUT/sp_meta.tar.gz; the new
#               networks replace the shipped ones for the later stages of the call (SP_INSTALL=0: not)
#   perception_speed  inference speed of the shipped perception networks -> $OUT/perception_speed_<symmetries>.json
#   sim robot planner episodes costs   the GPU benchmarks (eval/bench_*.py) -> $OUT/bench_*_gpu.json
#   eval        `gpp eval $EVAL_ARGS` for the rest of the call -> $OUT/eval (JSON lines, resumable)
# The tree and .whl must fit the 64 MiB a call carries: for an sp call, or any call that does not need the SP
# networks, move assets/weights/sp_* out of the working tree first (the sp stage makes and installs new ones;
# `git checkout -- assets/weights` restores them). A call with the shipped SP networks (e.g. `EVAL_COSTS=sp`)
# follows a call with .whl on the same warm machine and carries nothing: the wheels installed by the first stay.
# At most 8 files come back from a call: perception returns 5 (two configs, the segmenter's params, the
# completer's in two parts), sp 3 (two params files and sp_meta.tar.gz), each bench 1, eval 1 (eval.tar.gz).
# Files come back at most 2 folders below $OUT and 16 MiB each, so weights are flattened and large params are
# split (rejoin with `cat params.part.* > params.msgpack`). Run from the repository root with carry [".whl"]
# (/work/shared/tools/gpu-wheels.sh embreex ompl==2.0.1, then `rm .whl/pyopengl-*.whl`: with MUJOCO_GL=disable
# nothing imports OpenGL, and without it the wheels and the repository fit the 64 MiB a call carries). Example:
#   STAGES="perception" DATA_S=110 SEG_S=170 SHAPE_S=140 UNC_S=30 bash eval/gpu_session.sh
set -uo pipefail
start=$(date +%s)
stages=" ${STAGES:-perception costs robot} "
call=${CALL_SECONDS:-570}
left() { echo $(( call - ($(date +%s) - start) )); }
quiet() { grep --line-buffered -v -i -e "warp" -e "^WARNING" -e "^$" -e "unstable"; }
# the wheels go to /tmp/site, which stays while the machine is warm (e.g. the SP networks can travel beside the
# completer on a call that follows)
source eval/device_env.sh

flatten() {  # flatten <checkpoint dir> <target dir>: config.json + params (split when over 15 MB)
  mkdir -p "$2"
  cp "$1"/config.json "$2/" 2>/dev/null || return 0
  if [ "$(stat -c %s "$1"/params.msgpack)" -gt 15000000 ]; then
    split -b 15M "$1"/params.msgpack "$2/params.part."
  else
    cp "$1"/params.msgpack "$2/"
  fi
}

if [[ $stages == *" completion "* ]]; then
  recipe=${COMPLETION_RECIPE:-full}
  resume=assets/weights
  [ "$recipe" = full ] || resume=""  # the tiny dry-run's networks do not match the shipped widths
  timeout "$(left)" python3 train/perception_train.py --recipe "$recipe" --workers "$(nproc)" --data-dir /tmp/pdata \
    --out /tmp/completion_data --parts data --data-time-budget-s "${DATA_S:-100}" 2>&1 | quiet | tail -3
  read -r -a variants <<< "${COMPLETION_VARIANTS:-1:32}"
  i=0
  for variant in "${variants[@]}"; do
    rm -rf "/tmp/completion_$i"
    # shellcheck disable=SC2086
    XLA_PYTHON_CLIENT_PREALLOCATE=false timeout "$(left)" python3 train/perception_train.py --recipe "$recipe" \
      --data-dir /tmp/pdata --out "/tmp/completion_$i" --parts completion ${resume:+--resume "$resume"} \
      --coverage-weight "${variant%%:*}" --shape-batch-size "${variant#*:}" --shape-steps 1000000 \
      ${SHAPE_S:+--shape-seconds "$SHAPE_S"} ${UNC_S:+--uncertainty-seconds "$UNC_S"} ${COMPLETION_ARGS:-} \
      > "$OUT/completion_$i.log" 2>&1 &
    i=$((i + 1))
  done
  wait
  best="" best_mm=""
  for ((j = 0; j < i; j++)); do
    report=$(ls /tmp/completion_"$j"/training_*.json 2>/dev/null | head -1)
    [ -n "$report" ] || { echo "== completion variant $j: no report (see completion_$j.log)"; continue; }
    mm=$(python3 -c "import json, sys; print(json.load(open(sys.argv[1]))['completion_validation']['chamfer_mm'])" "$report")
    echo "== completion variant $j (${variants[$j]}): validation Chamfer $mm mm"
    flatten "/tmp/completion_$j/completion/packing" "$OUT/comp_$j"
    if [ -z "$best" ] || python3 -c "import sys; sys.exit(float(sys.argv[1]) >= float(sys.argv[2]))" "$mm" "$best_mm"; then
      best=$j best_mm=$mm
    fi
  done
  [ -n "$best" ] && echo "$best $best_mm" > "$OUT/best.txt" && ln -sfn "/tmp/completion_$best" /tmp/completion_best
  # at most 8 files come back from a call: best.txt, the logs and reports travel as one archive
  (cd "$OUT" && tar czf completion_meta.tar.gz $(ls best.txt 2>/dev/null) completion_*.log \
    -C /tmp $(cd /tmp && ls completion_[0-9]*/training_*.json 2>/dev/null) && rm -f best.txt completion_*.log)
fi
if [ -n "${COMPLETER_INSTALL:-}" ]; then
  if [ -f "/tmp/completion_$COMPLETER_INSTALL/completion/packing/params.msgpack" ]; then
    mkdir -p assets/weights/completion/default
    cp -r "/tmp/completion_$COMPLETER_INSTALL/completion/packing/." assets/weights/completion/default/
    echo "== installed completer $COMPLETER_INSTALL ($(readlink -f "/tmp/completion_$COMPLETER_INSTALL"))"
  else
    echo "== COMPLETER_INSTALL=$COMPLETER_INSTALL: no completer under /tmp/completion_$COMPLETER_INSTALL (a fresh" \
      "machine?): the tree's completer stays"
  fi
fi
if [[ $stages == *" perception "* ]]; then
  bash train/perception_gpu_job.sh --data-time-budget-s "${DATA_S:-90}" --segmentation-seconds "${SEG_S:-70}" \
    --shape-seconds "${SHAPE_S:-75}" --uncertainty-seconds "${UNC_S:-20}" ${PERCEPTION_RESUME:+--resume "$PERCEPTION_RESUME"} \
    ${PERCEPTION_ARGS:-}
  flatten "$OUT"/weights/segmentation/packing "$OUT/seg"
  flatten "$OUT"/weights/completion/packing "$OUT/comp"
  rm -rf "$OUT/weights" "$OUT/eval_gpu" "$OUT/speed.log"
fi
if [[ $stages == *" sp "* ]]; then
  XLA_PYTHON_CLIENT_MEM_FRACTION=0.7 timeout "$(left)" python3 train/sp_train.py --recipe "${SP_RECIPE:-full}" \
    --workers "$(nproc)" --data-dir /tmp/spdata --out /tmp/sp --data-budget-s "${SP_DATA_S:-230}" \
    --train-seconds "${SP_TRAIN_S:-60}" ${SP_ARGS:-} 2>&1 | quiet | tee "$OUT/sp_job.log" | tail -40
  flatten /tmp/sp/weights/sp_grasp/default "$OUT/spg"
  flatten /tmp/sp/weights/sp_place/default "$OUT/spp"
  cp /tmp/sp/eval/*.json "$OUT/spg/" 2>/dev/null
  # at most 8 files come back from a call: the configs, reports and log travel as one archive beside the two
  # params files (unpack with `tar xzf sp_meta.tar.gz` in the fetched folder)
  (cd "$OUT" && tar czf sp_meta.tar.gz $(ls spg/*.json spp/*.json sp_job.log 2>/dev/null) \
    && rm -f spg/*.json spp/*.json sp_job.log)
  # SP_TEST_DATA=1: the test1/test2 datasets come back too (sp_test.tar.gz, split in 15 MB parts; rejoin with
  # `cat sp_test.tar.gz.part.* | tar xz`), so other networks (e.g. the shipped ones) can be scored locally on
  # the very samples this call's networks were
  if [ "${SP_TEST_DATA:-0}" = 1 ] && [ -d /tmp/spdata/test1 ]; then
    tar czf /tmp/sp_test.tar.gz -C /tmp/spdata test1 test2 && split -b 15M /tmp/sp_test.tar.gz "$OUT/sp_test.tar.gz.part."
  fi
  # later stages of this call (planner bench, eval) use the new networks: they replace the shipped ones in the
  # device's copy of the tree (SP_INSTALL=0 keeps the shipped ones)
  if [ "${SP_INSTALL:-1}" = 1 ] && [ -f /tmp/sp/weights/sp_grasp/default/params.msgpack ] \
    && [ -f /tmp/sp/weights/sp_place/default/params.msgpack ]; then
    for net in sp_grasp sp_place; do
      mkdir -p "assets/weights/$net/default" && cp -r "/tmp/sp/weights/$net/default/." "assets/weights/$net/default/"
    done
    echo "== installed the new SP networks for the rest of the call"
  fi
fi
# perception_speed: the shipped networks' inference speed (eval/perception.py --speed-only; PERCEPTION_SPEED_ARGS
# adds arguments, e.g. "--symmetries 1" for the one-view segmenter) -> $OUT/perception_speed*.json
if [[ $stages == *" perception_speed "* ]] && [ "$(left)" -gt 30 ]; then
  for symmetries in ${PERCEPTION_SPEED_SYMMETRIES:-8 1}; do
    echo "== perception speed, $symmetries segmenter symmetries"
    timeout "$(left)" python3 eval/perception.py --speed-only --symmetries "$symmetries" --out /tmp/perception_speed \
      ${PERCEPTION_SPEED_ARGS:-} 2>&1 | quiet | tail -8
    cp /tmp/perception_speed/perception_eval.json "$OUT/perception_speed_$symmetries.json"
  done
fi
bench() {  # bench <name> <seconds, at most the time left> <output suffix> <args...>
  local name=$1 budget=$2 suffix=$3
  shift 3
  [ "$budget" -gt "$(left)" ] && budget=$(left)
  if [[ $stages == *" $name "* ]] && [ "$budget" -gt 20 ]; then
    echo "== bench_$name $suffix (${budget}s)"
    timeout "$budget" python3 "eval/bench_$name.py" "$@" --out "$OUT/bench_${name}${suffix}_gpu.json" 2>&1 | quiet
  fi
}
sp_cost=""
[ -f assets/weights/sp_grasp/default/config.json ] && sp_cost=sp
# largest batch first: each batch size pays its own MJX compilation (about 50 s), and JSON is written per batch
# shellcheck disable=SC2086
# SIM_VARIANTS="l=3 i=3,l=3 v=16": MJX settings swept at each batch after its main row (eval/bench_sim.py;
# "c=-1": every contact slot, the default before the fifteenth session's auto contact cap);
# SIM_HULL: vertices per collision hull (8: the fastest setting of the twelfth session's H200 table);
# SIM_SETTLE=False skips MJX settling (about 50 s of compilation per batch size)
bench sim "${SIM_S:-100}" "" --batches ${SIM_BATCHES:-4096 256 16 1} --max-hull-vertices "${SIM_HULL:-8}" \
  --iterations 4 ${SIM_SETTLE:+--mjx-settle "$SIM_SETTLE"} ${SIM_VARIANTS:+--mjx-variants $SIM_VARIANTS}
bench robot 60 "" --motion-queries 20 --reference-pairs 24
# all costs jitted, then the NumPy-reference planner on the cheap-to-reference costs (mc's loop: ~7 s/iteration)
# PLANNER_PROFILE=1: also a cProfile of each cost's plan of object 1 (the car), draws on the main thread
# (-> bench_planner*_gpu.profile.txt), to see where the per-iteration time goes on the accelerator
# shellcheck disable=SC2086
bench planner "${PLANNER_S:-70}" "" --objects 3 --no-reference --costs none step gq mc mc+gq cu $sp_cost \
  ${PLANNER_PROFILE:+--profile-object "$PLANNER_PROFILE"}
# sp with the narrow weight sets (in the tree at 0.73 MB a network, so they travel beside the wheels), each
# PLANNER_NARROW_S seconds; PLANNER_SP_SETS names them (default "narrow narrow_hm")
for sp_set in ${PLANNER_SP_SETS:-narrow narrow_hm}; do
  # shellcheck disable=SC2086
  bench planner "${PLANNER_NARROW_S:-40}" "_$sp_set" --objects 3 --no-reference --rejections 0 --costs sp \
    --sp "$sp_set" ${PLANNER_PROFILE:+--profile-object "$PLANNER_PROFILE"}
done
bench planner "${PLANNER_REF_S:-45}" _ref --objects 1 --costs step gq cu  # PLANNER_REF_S=0 skips it
bench episodes "${EPISODES_S:-150}" "" --episodes "${EPISODES_N:-32}" --batch 16 --iterations 20 --grasps 500 \
  --places 3
bench costs 60 "" --throughput-grasps 10000 --throughput-samples 256 --reference-fraction 0.1 --no-normals \
  --repeats 3
# episodes with `gpp eval` for the time left ($EVAL_COSTS, e.g. "step mc sp", and $EVAL_ARGS, e.g. "--task
# canonical --split test2 --episodes 200 --batch 8"): results are JSON lines written as episodes finish, so a run cut by the call's end
# keeps what it finished and resumes here (copy $OUT/eval/results/*.jsonl into the local run's results/)
if [[ $stages == *" eval "* ]] && [ "$(left)" -gt 30 ]; then
  echo "== gpp eval $EVAL_ARGS ($(left)s)"
  eval_start=$(date +%s)
  # one process per cost in $EVAL_COSTS, side by side (each its own JSON lines file), so every cost gets
  # episodes before the call ends; GPU memory is allocated on demand so the processes share the card
  export XLA_PYTHON_CLIENT_PREALLOCATE=false
  # EVAL_RESUME: a folder of the working tree (untracked, not ignored, so it travels) holding the JSON lines
  # of earlier calls; the episodes in them are skipped, so a column grows across calls
  mkdir -p "$OUT/eval/results"
  [ -n "${EVAL_RESUME:-}" ] && cp "$EVAL_RESUME"/*.jsonl "$OUT/eval/results/" 2>/dev/null
  # and the JSON lines of earlier calls on this warm machine (kept in /tmp/gpp_eval_results), so a follow-up
  # call continues without a round trip through the local machine (shard files of another N are skipped too)
  cp /tmp/gpp_eval_results/*.jsonl "$OUT/eval/results/" 2>/dev/null
  budget=$(( $(left) - 5 ))
  # EVAL_SHARDS=N splits each cost's column over N processes (`--shard I/N`); a local `gpp eval` with the same
  # arguments merges the shard files. A cost written "cost:N" (EVAL_COSTS="sp:8 gq:2") gets its own N: shard
  # processes skip the episodes of a merged results/<name>.jsonl in EVAL_RESUME, so N may change between calls
  # EVAL_PERCEPTIONS="gt gt-seg" runs each perception mode in its own processes too (leave --perception out
  # of EVAL_ARGS then); unset, EVAL_ARGS says which
  for entry in ${EVAL_COSTS:-step}; do
    cost=${entry%%:*}
    shards=${EVAL_SHARDS:-1}
    [ "$entry" != "$cost" ] && shards=${entry#*:}
    for perception in ${EVAL_PERCEPTIONS:-_}; do
      perception_args=""
      [ "$perception" != _ ] && perception_args="--perception $perception"
      for ((i = 0; i < shards; i++)); do
        shard_args=""
        [ "$shards" -gt 1 ] && shard_args="--shard $i/$shards"
        # shellcheck disable=SC2086
        timeout "$budget" python3 -m gpp.cli eval --cost "$cost" $perception_args $EVAL_ARGS $shard_args \
          --out "$OUT/eval" > "$OUT/eval_${cost//+/-}_${perception}_$i.log" 2>&1 &
      done
    done
  done
  wait
  for log in "$OUT"/eval_*_0.log; do tail -c 600 "$log" | quiet; echo; done
  echo "eval wall ${eval_start}..$(date +%s): $(( $(date +%s) - eval_start )) s"
  wc -l "$OUT"/eval/results/*.jsonl
  mkdir -p /tmp/gpp_eval_results && cp "$OUT"/eval/results/*.jsonl /tmp/gpp_eval_results/
  # at most 8 files come back from a call: the results, summaries and logs travel as one archive
  # (unpack with `tar xzf eval.tar.gz`; the JSON lines resume a local run of the same configuration)
  tar czf "$OUT/eval.tar.gz" -C "$OUT" eval $(cd "$OUT" && ls eval_*.log) && rm -rf "$OUT"/eval "$OUT"/eval_*.log
fi
ls -la "$OUT" "$OUT"/*
