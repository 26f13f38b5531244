# Here: make a one-lane batch NEW out of lane LANE of batch BATCH, so that it fits one device
# call's carry with the wheels (a 100-world lane is 7 MiB; four take two calls, and the second
# call of two is lost if the machine is taken back between them).
# runs/carry/$NEW gets lanes.json (that lane only) and a copy of the lane's carry (config, latest
# checkpoint); runs/device/$NEW/$LANE starts as a copy of runs/device/$BATCH/$LANE, so that
# `unpack_batch.sh <files_at> $NEW` merges the new metrics into the lane's whole history.
# Then: run carry [".whl", "runs/carry/$NEW"]: BATCH=$NEW SNAPSHOTS=0 STOP_AT=575 bash experiments/device/paper_batch.sh
# Usage: bash experiments/device/lane_batch.sh paper_fs forward_speed-s1 paper_fs1
set -euo pipefail
batch=$1 lane=$2 new=$3
py=python3; [ -x .venv/bin/python ] && py=.venv/bin/python
[ -d "runs/carry/$batch/$lane" ] || { echo "no runs/carry/$batch/$lane"; exit 1; }
[ -e "runs/carry/$new" ] && { echo "runs/carry/$new exists: remove it first"; exit 1; }
mkdir -p "runs/carry/$new" "runs/device/$new"
cp -r "runs/carry/$batch/$lane" "runs/carry/$new/"
"$py" - "runs/carry/$batch/lanes.json" "runs/carry/$new/lanes.json" "$lane" <<'PY'
import json, sys
lanes = [lane for lane in json.load(open(sys.argv[1])) if lane["name"] == sys.argv[3]]
assert lanes, f"{sys.argv[3]} is not a lane of {sys.argv[1]}"
json.dump(lanes, open(sys.argv[2], "w"), indent=2)
PY
[ -d "runs/device/$batch/$lane" ] && cp -r "runs/device/$batch/$lane" "runs/device/$new/"
echo "runs/carry/$new: $(du -sh "runs/carry/$new" | cut -f1)"
