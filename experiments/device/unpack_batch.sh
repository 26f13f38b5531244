# Here, after a paper_batch.sh call: unpack its lane tarballs from FILES_AT (the call's files)
# into runs/device/paper (everything, snapshots accumulating) and rebuild runs/carry/paper, what
# the next call carries (lanes.json, each lane's config, metrics, latest policy and only its
# latest checkpoint, so that four lanes and the wheels stay within the 64 MiB of a carry).
# Usage: bash experiments/device/unpack_batch.sh <files_at>
set -euo pipefail
files_at=$1
all=runs/device/paper carry=runs/carry/paper
mkdir -p "$all"
for tarball in "$files_at"/*.tar.gz; do tar xzf "$tarball" -C "$all"; done
cp "$files_at/batch.log" "$all/batch-$(date +%H%M%S).log" 2>/dev/null || true
rm -rf "$carry" && mkdir -p "$carry"
cp "$all/lanes.json" "$carry/"
for lane_dir in "$all"/*/; do
  lane=$(basename "$lane_dir")
  latest=$(ls "$lane_dir/checkpoints" | grep -xE '[0-9]+' | sort -n | tail -n 1)
  mkdir -p "$carry/$lane/checkpoints"
  cp "$lane_dir"/{config.json,metrics.jsonl,policy.msgpack} "$carry/$lane/"
  cp -r "$lane_dir/checkpoints/$latest" "$carry/$lane/checkpoints/"
  echo "$lane: update $latest, $(wc -l < "$lane_dir/metrics.jsonl") metric lines"
done
du -sh "$carry"
