# GPU session: train TASKS (default: forward) with PROFILE (default: fast) inside a BUDGET of
# seconds (default 400), then measure env throughput (BENCH_WORLDS).
# PARALLEL=1 trains all tasks at once, one process each on the same GPU (each gets 1/n of its
# memory): the compiles overlap on the CPU cores and the GPU sees n x the worlds.
# Usage there: TASKS="forward backward" PARALLEL=1 bash experiments/device/train_tasks.sh
# Brings back $OUT/<task>-<profile>.tar.gz (config, metrics, policy snapshots, log; no
# checkpoints) and env_speed.json.
source experiments/device/setup.sh || exit 1
budget=${BUDGET:-400}
profile=${PROFILE:-fast}
tasks=(${TASKS:-forward})
mkdir -p runs/device

train_one() {  # task seconds
  timeout "$2" python3 -m a1_brax.train --task "$1" --profile "$profile" \
    --run-dir "runs/device/$1-$profile" $TRAIN_ARGS 2>&1 | grep --line-buffered -v "warp" \
    > "runs/device/$1-$profile/train.log"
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
for task in "${tasks[@]}"; do
  tar czf "$OUT/$task-$profile.tar.gz" --exclude=checkpoints --exclude=tb -C runs/device "$task-$profile"
done
if [ -n "${BENCH_WORLDS:-}" ]; then
  timeout "${BENCH_SECONDS:-150}" python3 experiments/bench_env.py --task forward \
    --worlds $BENCH_WORLDS --steps 200 --out "$OUT/env_speed.json" 2>&1 | grep -v "warp"
fi
