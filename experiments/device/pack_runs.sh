# There (or here, for a test): pack the runs of train_tasks.sh's entries for the trip back, as
# $OUT/<entry>-<profile>.tar.gz (config, metrics, final policy, log; checkpoints too with
# KEEP_CHECKPOINTS=1) and $OUT/<entry>-<profile>-policies.tar.gz (the snapshots of every 100th
# update). The transfer back refuses a file name with "+" and a file over 16 MiB (an 800-update
# run's 16 snapshots of 1.1 MiB each): so "+" is "_" in these names, and the
# snapshots travel apart, one in two. With SNAPSHOTS_APART=0 they travel inside the run's file
# (one file a run, for calls with more runs than the transfer's file count; short runs only).
# Usage: OUT=<dir> bash experiments/device/pack_runs.sh PROFILE ENTRY... (from the repo root)
set -euo pipefail
profile=$1; shift
OUT=$(cd "$OUT" && pwd)  # the snapshots are packed from inside runs/device
for entry in "$@"; do
  run="$entry-$profile" name="${entry//+/_}-$profile"
  exclude=--exclude=checkpoints; [ "${KEEP_CHECKPOINTS:-0}" = 1 ] && exclude=
  if [ "${SNAPSHOTS_APART:-1}" = 0 ]; then
    tar czf "$OUT/$name.tar.gz" $exclude --exclude=tb -C runs/device "$run"; continue
  fi
  tar czf "$OUT/$name.tar.gz" $exclude --exclude=tb --exclude="$run/policies/*" -C runs/device "$run"
  snapshots=$(cd runs/device && ls "$run"/policies/*00.msgpack 2>/dev/null || true)
  if [ -n "$snapshots" ]; then (cd runs/device && tar czf "$OUT/$name-policies.tar.gz" $snapshots); fi
done
