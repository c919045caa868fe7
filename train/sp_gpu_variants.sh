#!/usr/bin/env bash
# SP networks in several variants trained on one SP dataset, in one device call (at most 10 minutes).
#
# The data live in /tmp/spdata on the device machine: the first variant generates (or resumes) them for SP_DATA_S
# seconds on every core (0: use them as they are), and a later call on the same warm machine finds them there
# (as it finds those of `eval/gpu_session.sh` STAGES=sp).
# SP_DATA_ARGS must be the data arguments of the call that made them (a directory made with another config is
# refused). The datasets interleave by their fraction done, so with one-shard test sets ("--shards N V 1 1": the
# tests are scored on the CPU on one's own test data afterwards) their shard comes only once half the train
# shards exist; before that the training stops with "has no shards yet" (resume with more SP_DATA_S).
# Each variant "recipe[:mirror][:free]" (SP_VARIANTS, default "full narrow"; :free trains the grasp network
# on the obstacle-free grasps alone, `--grasp-samples obstacle_free`) trains both networks for
# SP_TRAIN_S seconds each and lands under /tmp/spv/<recipe>[_mirror][_free]/weights on the machine. Back under $OUT:
# the reference-width params (over 15 MB a file is split: rejoin with `cat params.part.* > params.msgpack`) as
# <variant>_<grasp|place>.msgpack, and sp_variants.tar.gz with every config.json, the narrow networks' params,
# the evaluation reports and the logs. Example (twenty-sixth session: 300 s, then 100 s on the warm machine):
#   SP_VARIANTS=full SP_DATA_S=300 SP_TRAIN_S=60 SP_DATA_ARGS="--shards 1200 48 1 1 --grasps-per-object 96" \
#       bash train/sp_gpu_variants.sh
set -uo pipefail
source eval/device_env.sh
read -r -a data_args <<< "${SP_DATA_ARGS:-}"
budget=${SP_DATA_S:-0}
mkdir -p /tmp/spv "$OUT"
for variant in ${SP_VARIANTS:-full narrow}; do
  recipe=${variant%%:*}
  name=$recipe extra=()
  if [[ $variant == *:mirror* ]]; then name=${name}_mirror extra+=(--mirror-augment); fi
  if [[ $variant == *:free* ]]; then name=${name}_free extra+=(--grasp-samples obstacle_free); fi
  workers=$(nproc)
  if [ "$budget" = 0 ]; then workers=1; fi  # one process and no budget left: no shard is started
  echo "== variant $name (data budget ${budget} s)"
  XLA_PYTHON_CLIENT_MEM_FRACTION=0.7 python3 train/sp_train.py --recipe "$recipe" --workers "$workers" \
    --data-dir /tmp/spdata --out "/tmp/spv/$name" --data-budget-s "$budget" --train-seconds "${SP_TRAIN_S:-60}" \
    "${data_args[@]}" "${extra[@]}" > "/tmp/spv/$name.log" 2>&1
  grep -v -i -e "warp" -e "^WARNING" "/tmp/spv/$name.log" | grep -e "^|" -e "SP data (" -e "done in" | tail -12
  budget=0
  for net in grasp place; do
    params=/tmp/spv/$name/weights/sp_$net/default/params.msgpack
    [ -f "$params" ] || continue
    if [ "$(stat -c %s "$params")" -gt 15000000 ]; then
      split -b 15M "$params" "$OUT/${name}_$net.part."
    elif [ "$recipe" = full ]; then
      cp "$params" "$OUT/${name}_$net.msgpack"
    fi
  done
done
(cd /tmp/spv && tar czf "$OUT/sp_variants.tar.gz" ./*.log $(find . -name config.json) \
  $(find . -path "*narrow*" -name params.msgpack) $(find . -path "*/eval/*" -name "*.json"))
ls -la "$OUT"
