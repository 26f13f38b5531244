# On a GPU, for the fast profile's time to a walking robot: train `forward` with the fast profile alone on the
# GPU, then score its last policy snapshots (>= MIN_UPDATE) over 100 episodes at full
# randomisation in MJX (seed 0, the reported seed: this measures a curve, it picks nothing).
# The wall time to a snapshot is metrics.jsonl's `wall_time` at its update (process start to the
# end of that update, compile included). Then, with BENCH_WORLDS, bench.py's raw and ours
# sections at those world counts.
# Usage there: TRAIN_ARGS="--set train.num_updates=500" BENCH_WORLDS="1024 16384" bash experiments/device/time_to_walk.sh
# Brings back $OUT/forward-fast-solo.tar.gz (config, metrics, snapshots, train and eval logs,
# snapshots.json) and bench-<card>-<date>.{json,md}.
source experiments/device/setup.sh || exit 1
run=runs/device/forward-fast-solo
rm -rf "$run" && mkdir -p "$run"
timeout "${TRAIN_SECONDS:-240}" python3 -m a1_brax.train --task forward --profile fast \
  --run-dir "$run" $TRAIN_ARGS 2>&1 | grep --line-buffered -v "warp" > "$run/train.log"
tail -n 2 "$run/train.log"
timeout "${EVAL_SECONDS:-200}" python3 experiments/select_snapshot.py "$run" --engine mjx \
  --episodes 100 --seed 0 --min-update "${MIN_UPDATE:-400}" 2>&1 | grep -v "warp" | tee "$run/select.log"
tar czf "$OUT/forward-fast-solo.tar.gz" --exclude=checkpoints --exclude=tb -C runs/device forward-fast-solo
if [ -n "${BENCH_WORLDS:-}" ]; then
  python3 experiments/bench.py --worlds $BENCH_WORLDS --skip-brax --max-seconds "${BENCH_SECONDS:-150}" \
    --out-dir "$OUT" 2>&1 | grep -v "warp" | tail -n 20
fi
