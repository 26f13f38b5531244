# GPU session: train TASKS (default: forward) one after another with PROFILE (default: fast)
# inside a BUDGET of seconds (default 400), then measure env throughput (BENCH_WORLDS).
# Usage there: TASKS="forward backward" bash experiments/device/train_tasks.sh
# Brings back $OUT/runs.tar.gz (config, metrics, policy, log of each run) and env_speed.json.
source experiments/device/setup.sh || exit 1
budget=${BUDGET:-400}
mkdir -p runs/device
for task in ${TASKS:-forward}; do
  left=$((budget - SECONDS))
  [ "$left" -lt 60 ] && { echo "skipping $task: ${left}s left"; continue; }
  echo "=== $task (${PROFILE:-fast}), ${left}s left"
  timeout "$left" python3 -m a1_brax.train --task "$task" --profile "${PROFILE:-fast}" \
    --run-dir "runs/device/$task-${PROFILE:-fast}" $TRAIN_ARGS 2>&1 | grep -v "warp" \
    | tee "runs/device/$task-${PROFILE:-fast}.log"
done
tar czf "$OUT/runs.tar.gz" --exclude=checkpoints --exclude=tb runs/device
if [ -n "${BENCH_WORLDS:-}" ]; then
  timeout "${BENCH_SECONDS:-150}" python3 experiments/bench_env.py --task forward \
    --worlds $BENCH_WORLDS --steps 200 --out "$OUT/env_speed.json" 2>&1 | grep -v "warp"
fi
