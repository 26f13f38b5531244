# Here: take a batch that trained on this machine's CPU (`python -m a1_brax.batch --run-dir
# RUN_DIR ...`, or `--resume runs/cpu/BATCH`) into the same places a GPU job's return goes,
# so that GPU calls and CPU stretches can take turns on one batch: RUN_DIR is packed as
# paper_batch.sh packs its return (pack_batch.sh: lanes.json and, per lane, config, metrics,
# latest policy, all its snapshots and, unless the lane has finished, its latest checkpoint) and
# handed to unpack_batch.sh, which merges it into runs/device/BATCH and rebuilds runs/carry/BATCH
# (and the kept tarball, if any). While the CPU run goes on, adopt a copy of its directory
# (updates after its latest checkpoint are not taken).
# Usage: bash experiments/device/adopt_local_batch.sh RUN_DIR BATCH
set -euo pipefail
shopt -s nullglob
run_dir=${1:?RUN_DIR} batch=${2:?BATCH}
[ -f "$run_dir/lanes.json" ] || { echo "$run_dir: no lanes.json (not a batch run directory)"; exit 1; }
returned=$(mktemp -d)
bash "$(dirname "$0")/pack_batch.sh" "$run_dir" > "$returned/$batch.tar.gz.part00"
bash "$(dirname "$0")/unpack_batch.sh" "$returned" "$batch"
rm -rf "$returned"
