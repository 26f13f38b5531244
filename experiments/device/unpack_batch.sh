# Here, after a paper_batch.sh call: unpack what batch BATCH (default: paper) brought back
# (FILES_AT) into runs/device/$BATCH, where everything accumulates (metrics merged by update,
# snapshots, checkpoints), and rebuild runs/carry/$BATCH, what the next call carries: lanes.json
# and each lane's config and latest checkpoint only (no metrics: the device appends the new ones
# to an empty file), so that four 100-world lanes (7-9 MB each) and the wheels stay within the
# 64 MiB of a carry.
# Usage: bash experiments/device/unpack_batch.sh <files_at> [BATCH]
set -euo pipefail
files_at=$1 batch=${2:-paper}
all=runs/device/$batch carry=runs/carry/$batch
py=python3; [ -x .venv/bin/python ] && py=.venv/bin/python
mkdir -p "$all"
incoming=$(mktemp -d)
cat "$files_at/$batch".tar.gz.part* | tar xzf - -C "$incoming"
for lane_dir in "$incoming"/*/; do  # merge the metrics by update (the newer record wins)
  lane=$(basename "$lane_dir")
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
for lane in $("$py" -c "import json, sys; print(' '.join(l['name'] for l in json.load(open(sys.argv[1]))))" "$all/lanes.json"); do
  lane_dir="$all/$lane"
  latest=$(ls "$lane_dir/checkpoints" | grep -xE '[0-9]+' | sort -n | tail -n 1)
  mkdir -p "$carry/$lane/checkpoints"
  cp "$lane_dir/config.json" "$carry/$lane/"
  cp -r "$lane_dir/checkpoints/$latest" "$carry/$lane/checkpoints/"
  echo "$lane: checkpoint $latest, metrics to update $(tail -n 1 "$lane_dir/metrics.jsonl" | "$py" -c 'import json, sys; print(json.load(sys.stdin)["update"])')"
done
du -sh "$carry"
