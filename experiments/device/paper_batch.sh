# GPU call: the paper's configuration (100 worlds x 128 steps x 5000 updates) of TASKS as the
# lanes of one program (a1_brax/batch.py), stopping with a checkpoint before the call's limit.
# The batch lives in runs/carry/paper, which travels both ways: carry it in (it is resumed when it
# holds lanes.json) and unpack what comes back with experiments/device/unpack_batch.sh. While the
# machine stays warm (a next call within 30 s), its own copy is still there: then leave it out of
# `carry`, which would otherwise replace it.
# Usage there: TASKS="forward backward turn_cw turn_ccw" STOP_AT=540 bash experiments/device/paper_batch.sh
# Brings back $OUT/<lane>.tar.gz (config, this call's metrics, latest policy, latest checkpoint),
# $OUT/policies.tar.gz.partNN (this call's policy snapshots of every lane) and $OUT/batch.log.
source experiments/device/setup.sh || exit 1
dir=runs/carry/paper
export JAX_COMPILATION_CACHE_DIR=$PWD/runs/jax_cache  # reused while the machine stays warm
touch /tmp/call_start
if [ -f "$dir/lanes.json" ]; then
  start="--resume $dir"
else
  start="--run-dir $dir --tasks ${TASKS:-forward backward turn_cw turn_ccw} --profile paper"
fi
limit=$(( ${STOP_AT:-540} - SECONDS ))  # seconds left for python, packing excluded
echo "python gets ${limit}s"
[ "$limit" -ge 90 ] || { echo "too little time left (${limit}s) for a compile and a chunk"; exit 1; }
python3 -m a1_brax.batch $start --time-limit "$limit" $BATCH_ARGS 2>&1 | grep --line-buffered -v warp \
  | tee "$OUT/batch.log" | awk 'NR <= 3 || NR % 10 == 0'
status=${PIPESTATUS[0]}
tail -n 2 "$OUT/batch.log"
[ "$status" = 0 ] || echo "a1_brax.batch exited with $status: packing what it saved"
for lane_dir in "$dir"/*/; do  # the lanes: what the next call needs, and the new metrics
  lane=$(basename "$lane_dir")
  latest=$(ls "$lane_dir/checkpoints" 2>/dev/null | grep -xE '[0-9]+' | sort -n | tail -n 1)
  [ -n "$latest" ] || continue
  (cd "$dir" && { ls lanes.json "$lane"/config.json "$lane"/metrics.jsonl "$lane"/policy.msgpack;
    find "$lane/checkpoints/$latest"; } | tar czf "$OUT/$lane.tar.gz" --no-recursion -T -)
  echo "$lane: checkpoint $latest, $(du -h "$OUT/$lane.tar.gz" | cut -f1)"
done
# This call's policy snapshots (1.2 MB each at 512x512), in parts under the 16 MiB of a file.
(cd "$dir" && find . -path "*/policies/*" -type f -newer /tmp/call_start | tar czf - -T -) \
  | split -b 15M -d - "$OUT/policies.tar.gz.part"
ls -la "$OUT"
