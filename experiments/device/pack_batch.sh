# The return of a batch run directory as one gzipped tar on stdout, what unpack_batch.sh takes:
# lanes.json and, per lane with a checkpoint, its config, metrics and latest policy, its latest
# checkpoint unless the lane has finished (its checkpoint's update reaches train.num_updates: a
# finished lane needs none, and an older one must not travel again), and its policy snapshots
# (policies/NNNNNN.msgpack) of updates after SINCE (default 0: all; LANE=SINCE sets one lane's),
# none if SNAPSHOTS=0. A lane without a checkpoint is left out. Each lane's line goes to stderr.
# Used by paper_batch.sh (on the GPU node) and adopt_local_batch.sh (here).
# Usage: [SNAPSHOTS=0] [SINCE=N] bash experiments/device/pack_batch.sh RUN_DIR [LANE=SINCE ...] > batch.tar.gz
set -euo pipefail
shopt -s nullglob
run_dir=${1:?RUN_DIR}
shift
[ -f "$run_dir/lanes.json" ] || { echo "$run_dir: no lanes.json (not a batch run directory)" >&2; exit 1; }
declare -A since
for pair in "$@"; do since[${pair%%=*}]=${pair#*=}; done
py=python3; [ -x .venv/bin/python ] && py=$PWD/.venv/bin/python
cd "$run_dir"
{
  echo lanes.json
  for lane_dir in */; do
    lane=${lane_dir%/}
    latest=$(ls "$lane/checkpoints" 2>/dev/null | grep -xE '[0-9]+' | sort -n | tail -n 1 || true)
    [ -n "$latest" ] || { echo "$lane: no checkpoint, left out" >&2; continue; }
    for file in config.json metrics.jsonl policy.msgpack; do
      if [ -f "$lane/$file" ]; then echo "$lane/$file"; else echo "$lane: no $file" >&2; fi
    done
    [ -f "$lane/hosts.jsonl" ] && echo "$lane/hosts.jsonl"  # where it ran
    total=$("$py" -c "import json, sys; print(json.load(open(sys.argv[1]))['train']['num_updates'])" "$lane/config.json" \
            || echo "?")
    [ "$latest" -ge "$total" ] 2>/dev/null || find "$lane/checkpoints/$latest"  # unknown total: packed
    after=${since[$lane]:-${SINCE:-0}}
    if [ "${SNAPSHOTS:-1}" != 0 ]; then
      for snapshot in "$lane"/policies/*.msgpack; do
        update=$(basename "$snapshot" .msgpack)
        if [ $((10#$update)) -gt "$after" ]; then echo "$snapshot"; fi
      done
    fi
    echo "$lane: checkpoint $latest of $total, snapshots after $after" >&2
  done
} | tar czf - --no-recursion -T -
