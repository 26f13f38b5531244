# GPU call: the paper's configuration (100 worlds x 128 steps x 5000 updates) of TASKS x SEEDS as
# the lanes of one program (a1_brax/batch.py), stopping with a checkpoint before STOP_AT seconds.
# BATCH names the batch (default: paper); it lives in runs/carry/$BATCH, which travels both ways:
# carry it in (it is resumed when it holds lanes.json) and unpack what comes back with
# `bash experiments/device/unpack_batch.sh <files_at> $BATCH` (and, for a batch that outlives the
# checkout, `bash experiments/device/keep_batch.sh save $BATCH <results dir>`: runs/ is not kept).
# While the machine stays warm (a next call within 30 s), its own copy is still there: then leave
# it out of `carry`, which would otherwise replace it. Two batches can follow each other in one
# call (STOP_AT counts from each script's start).
# Usage there:
#   STOP_AT=575 bash experiments/device/paper_batch.sh      # forward backward turn_cw turn_ccw; timeout_s=600
#   BATCH=paper_fs TASKS=forward_speed SEEDS="0 1 2 3" SNAPSHOTS=0 STOP_AT=300 bash experiments/device/paper_batch.sh
# Brings back $OUT/$BATCH.tar.gz.partNN (parts of 15 MB of one tarball: lanes.json and, per
# lane, its config, its metrics, its latest policy, its latest checkpoint unless the lane has
# finished, and its policy snapshots of updates after SINCE, unless SNAPSHOTS=0) and
# $OUT/$BATCH.log. SINCE (an update) defaults to each lane's checkpoint when the call starts; after
# a call whose files did not come back, set it to the last update unpacked here, so that the
# snapshots that call made on the warm machine come back too.
source experiments/device/setup.sh || exit 1
batch=${BATCH:-paper}
dir=runs/carry/$batch
export JAX_COMPILATION_CACHE_DIR=$PWD/runs/jax_cache  # reused while the machine stays warm
latest_checkpoint() { ls "$1/checkpoints" 2>/dev/null | grep -xE '[0-9]+' | sort -n | tail -n 1; }
# a batch kept across checkouts (experiments/device/keep_batch.sh) travels in the tree: unpack it
# unless the carry (or the warm machine) already holds the batch
if [ ! -d "$dir" ] && [ -f "experiments/carry/$batch.tar.gz" ]; then
  mkdir -p runs/carry && tar xzf "experiments/carry/$batch.tar.gz" -C runs/carry || exit 1
  echo "$batch: from experiments/carry/$batch.tar.gz: $(cd "$dir" && ls -d */checkpoints/* | tr '\n' ' ')"
fi
declare -A since  # lane -> snapshots after this update are packed
for lane_dir in "$dir"/*/; do
  [ -d "$lane_dir" ] || continue
  lane=$(basename "$lane_dir"); first=$(latest_checkpoint "$lane_dir")
  since[$lane]=${SINCE:-${first:-0}}
done
if [ -f "$dir/lanes.json" ]; then
  start="--resume $dir"
else
  start="--run-dir $dir --tasks ${TASKS:-forward backward turn_cw turn_ccw} --seeds ${SEEDS:-0} --profile paper"
fi
# python's --time-limit counts from its batch setup: its import and exit and the packing after it
# took up to 25 s more (a call of STOP_AT=585 under a 600 s limit was killed while packing)
limit=$(( ${STOP_AT:-540} - SECONDS - 25 ))
echo "$batch: python gets ${limit}s"
[ "$limit" -ge 90 ] || { echo "too little time left (${limit}s) for a compile and a chunk"; exit 1; }
python3 -m a1_brax.batch $start --time-limit "$limit" $BATCH_ARGS 2>&1 | grep --line-buffered -v warp \
  | tee "$OUT/$batch.log" | awk 'NR <= 3 || NR % 10 == 0'
status=${PIPESTATUS[0]}
tail -n 2 "$OUT/$batch.log"
[ "$status" = 0 ] || echo "a1_brax.batch exited with $status: packing what it saved"
[ -f "$dir/lanes.json" ] || exit 1
rm -f "$OUT/$batch".tar.gz.part*
since_args=(); for lane in "${!since[@]}"; do since_args+=("$lane=${since[$lane]}"); done
bash experiments/device/pack_batch.sh "$dir" "${since_args[@]}" | split -b 15M -d - "$OUT/$batch.tar.gz.part"
[ "${PIPESTATUS[0]}" = 0 ] || echo "pack_batch.sh failed: the tarball may lack files (see above)"
ls -la "$OUT"
