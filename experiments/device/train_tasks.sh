# On a GPU: train TASKS (default: forward) with PROFILE (default: fast) inside a BUDGET of
# seconds (default 400), then measure env throughput (BENCH_WORLDS).
# PARALLEL=1 trains all tasks at once, one process each on the same GPU (each gets 1/n of its
# memory): the compiles overlap on the CPU cores and the GPU sees n x the worlds.
# Usage there: TASKS="forward backward" PARALLEL=1 bash experiments/device/train_tasks.sh
# A TASKS entry "task+label" is a variant: it trains `task` into runs/device/task+label-<profile>
# with the extra arguments in $ARGS_label, e.g.
#   TASKS="omni omni+paper" ARGS_paper="--set task.paper_command_prob=1.0" PARALLEL=1 bash ...
# A run whose directory already holds checkpoints (carried back in) is resumed, not restarted.
# Brings back $OUT/<entry>-<profile>.tar.gz (config, metrics, final policy, log; the checkpoints
# too with KEEP_CHECKPOINTS=1, to resume in a later call), <entry>-<profile>-policies.tar.gz (the
# snapshots of every 100th update) and env_speed.json; a "+" in an entry is "_" in these names.
source experiments/device/setup.sh || exit 1
budget=${BUDGET:-400}
profile=${PROFILE:-fast}
tasks=(${TASKS:-forward})
mkdir -p runs/device

train_one() {  # entry seconds
  local task=${1%%+*} label= dir="runs/device/$1-$profile" extra= start
  [ "$task" != "$1" ] && label=${1#*+} && extra="ARGS_$label" && extra=${!extra}
  start="--task $task --profile $profile --run-dir $dir"  # a resumed run keeps its task and profile
  [ -d "$dir/checkpoints" ] && [ -n "$(ls "$dir/checkpoints")" ] && start="--resume $dir"
  timeout "$2" python3 -m a1_brax.train $start \
    $TRAIN_ARGS $extra 2>&1 | grep --line-buffered -v "warp" >> "$dir/train.log"
}

for task in "${tasks[@]}"; do mkdir -p "runs/device/$task-$profile"; done
if [ "${PARALLEL:-0}" = 1 ]; then
  export XLA_PYTHON_CLIENT_MEM_FRACTION=$(python3 -c "print(round(0.9 / ${#tasks[@]}, 3))")
  for task in "${tasks[@]}"; do train_one "$task" $((budget - SECONDS)) & done
  while [ -n "$(jobs -r)" ]; do sleep 30; for t in "${tasks[@]}"; do
    echo "[$SECONDS s] $t: $(tail -c 300 runs/device/$t-$profile/train.log | tr '\r' '\n' | tail -n 1)"; done; done
  wait
else
  for task in "${tasks[@]}"; do
    left=$((budget - SECONDS))
    [ "$left" -lt 60 ] && { echo "skipping $task: ${left}s left"; continue; }
    echo "=== $task ($profile), ${left}s left"
    train_one "$task" "$left"; tail -n 3 "runs/device/$task-$profile/train.log"
  done
fi
bash experiments/device/pack_runs.sh "$profile" "${tasks[@]}"
if [ -n "${BENCH_WORLDS:-}" ]; then
  timeout "${BENCH_SECONDS:-150}" python3 experiments/bench_env.py --task forward \
    --worlds $BENCH_WORLDS --steps 200 --out "$OUT/env_speed.json" 2>&1 | grep -v "warp"
fi
