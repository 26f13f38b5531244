# Here, after a paper_batch.sh call: unpack what batch BATCH (default: paper) brought back
# (FILES_AT) into runs/device/$BATCH, where everything accumulates (metrics merged by update,
# snapshots, checkpoints), and rebuild runs/carry/$BATCH, what the next call carries: lanes.json
# and each unfinished lane's config and latest checkpoint only (no metrics: the device appends
# the new ones to an empty file). Four 100-world lanes are 29 MiB: with the wheels and the tree
# they take two calls to carry in (docs/GPU.md). When every lane has run its updates (its metrics
# reach train.num_updates), the batch is finished: runs/carry/$BATCH is removed, as a finished
# lane brings no checkpoint back and an older one must not be carried in again.
# Usage: bash experiments/device/unpack_batch.sh <files_at> [BATCH]
set -euo pipefail
shopt -s nullglob
files_at=$1 batch=${2:-paper}
all=runs/device/$batch carry=runs/carry/$batch
py=python3; [ -x .venv/bin/python ] && py=.venv/bin/python
parts=("$files_at/$batch".tar.gz.part*)
[ ${#parts[@]} -gt 0 ] || { echo "no $batch.tar.gz.part* in $files_at"; exit 1; }
mkdir -p "$all"
incoming=$(mktemp -d)
cat "${parts[@]}" | tar xzf - -C "$incoming"
for lane_dir in "$incoming"/*/; do  # merge the metrics by update (the newer record wins)
  lane=$(basename "$lane_dir")
  [ -f "$lane_dir/metrics.jsonl" ] || continue
  "$py" - "$all/$lane/metrics.jsonl" "$lane_dir/metrics.jsonl" <<'PY'
import json, sys
from pathlib import Path
old, new = Path(sys.argv[1]), Path(sys.argv[2])
records = {}
for path in (old, new):
    if path.is_file():
        for line in path.read_text().splitlines():
            if line.strip():
                records[json.loads(line)["update"]] = line
new.write_text("".join(records[u] + "\n" for u in sorted(records)))
PY
done
cp -r "$incoming"/. "$all"/
rm -rf "$incoming"
cp "$files_at/$batch.log" "$all/batch-$(date +%Y%m%d-%H%M%S).log" 2>/dev/null || true
rm -rf "$carry" && mkdir -p "$carry"
cp "$all/lanes.json" "$carry/"
unfinished=0
for lane in $("$py" -c "import json, sys; print(' '.join(l['name'] for l in json.load(open(sys.argv[1]))))" "$all/lanes.json"); do
  lane_dir="$all/$lane"
  read -r done_to total < <("$py" - "$lane_dir" <<'PY'
import json, sys
from pathlib import Path
lane = Path(sys.argv[1])
lines = (lane / "metrics.jsonl").read_text().splitlines() if (lane / "metrics.jsonl").is_file() else []
last = json.loads(lines[-1])["update"] if lines else 0
print(last, json.loads((lane / "config.json").read_text())["train"]["num_updates"])
PY
)
  latest=$(ls "$lane_dir/checkpoints" 2>/dev/null | grep -xE '[0-9]+' | sort -n | tail -n 1 || true)
  if [ "$done_to" -ge "$total" ]; then
    echo "$lane: finished (metrics to update $done_to of $total)"
    continue
  fi
  unfinished=$((unfinished + 1))
  [ -n "$latest" ] || { echo "$lane: metrics to update $done_to but no checkpoint here: the batch cannot resume"; exit 1; }
  mkdir -p "$carry/$lane/checkpoints"
  cp "$lane_dir/config.json" "$carry/$lane/"
  cp -r "$lane_dir/checkpoints/$latest" "$carry/$lane/checkpoints/"
  echo "$lane: checkpoint $latest, metrics to update $done_to of $total"
done
if [ "$unfinished" = 0 ]; then
  rm -rf "$carry"
  echo "$batch: finished; nothing to carry (runs/device/$batch holds it all)"
else
  du -sh "$carry"
fi
# a batch kept in the tree (experiments/device/keep_batch.sh): its tarball follows this unpack
[ -f "experiments/carry/$batch.tar.gz" ] && bash "$(dirname "$0")/keep_batch.sh" carry "$batch"
true
