# Here: keep a paper batch across checkouts. runs/ is ignored, so a fresh checkout has none, and
# an unfinished batch would lose its checkpoints and the metrics of every update so far.
#   save BATCH DIR     after unpack_batch.sh: each lane's config and gzipped metrics (its whole
#                      history, runs/device/BATCH) into DIR/<lane>/ (commit them under
#                      experiments/results/), and, while the batch is unfinished, its carry
#                      (runs/carry/BATCH: lanes.json, each lane's config and latest checkpoint,
#                      7 MiB a 100-world lane) into experiments/carry/BATCH.tar.gz: commit it
#                      too, as the only copy a fresh checkout gets
#   carry BATCH        only the tarball, refreshed from runs/carry/BATCH (or removed once the
#                      batch has finished): unpack_batch.sh runs it after every unpack of a batch
#                      that has one, so that the tree never sends an older checkpoint than here
#   restore BATCH DIR  in a fresh checkout: runs/device/BATCH from DIR's metrics, and
#                      runs/carry/BATCH from experiments/carry/BATCH.tar.gz, so that the next
#                      call carries runs/carry/BATCH and unpack_batch.sh merges into the whole history
# The tarball is tracked, so every call that sends the working tree sends it (mind a 64 MiB
# limit on what a call sends); `git rm` it once unpack_batch.sh says the batch is finished.
# Usage: bash experiments/device/keep_batch.sh save paper_fs1 experiments/results/<topic>/paper_fs1
set -euo pipefail
shopt -s nullglob
mode=${1:?save, carry or restore} batch=${2:?BATCH} dir=${3:-}
all=runs/device/$batch carry=runs/carry/$batch tarball=experiments/carry/$batch.tar.gz
pack_carry() {  # reproducible bytes (sorted names, no times or owners): a save that changes nothing adds no blob
  if [ -d "$carry" ]; then
    mkdir -p experiments/carry
    tar --sort=name --mtime=@0 --owner=0 --group=0 --numeric-owner -cf - -C runs/carry "$batch" | gzip -n > "$tarball"
    echo "$tarball: $(du -h "$tarball" | cut -f1), $(for l in "$carry"/*/checkpoints; do echo "$(basename "$(dirname "$l")") $(ls "$l")"; done | tr '\n' ' ')(commit it: a fresh checkout's only copy of the checkpoints)"
  else
    rm -f "$tarball"
    echo "$batch: finished, no carry to keep${1:+; git rm $tarball if it was committed}"
  fi
}
[ "$mode" = carry ] || [ -n "$dir" ] || { echo "$mode needs DIR"; exit 1; }
case $mode in
carry) pack_carry 1 ;;
save)
  [ -d "$all" ] || { echo "no $all: unpack the batch first"; exit 1; }
  for lane_dir in "$all"/*/; do
    lane=$(basename "$lane_dir")
    [ -f "$lane_dir/metrics.jsonl" ] || continue
    mkdir -p "$dir/$lane"
    cp "$lane_dir/config.json" "$dir/$lane/"
    gzip -9 -c "$lane_dir/metrics.jsonl" > "$dir/$lane/metrics.jsonl.gz"
    echo "$dir/$lane: metrics to update $(tail -n 1 "$lane_dir/metrics.jsonl" | sed 's/.*"update": *\([0-9]*\).*/\1/')"
  done
  pack_carry
  ;;
restore)
  [ -f "$tarball" ] || { echo "no $tarball"; exit 1; }
  [ -e "$carry" ] && { echo "$carry exists: remove it first"; exit 1; }
  for gz in "$dir"/*/metrics.jsonl.gz; do
    lane=$(basename "$(dirname "$gz")")
    mkdir -p "$all/$lane"
    cp "$(dirname "$gz")/config.json" "$all/$lane/"
    gzip -d -c "$gz" > "$all/$lane/metrics.jsonl"
  done
  mkdir -p runs/carry
  tar xzf "$tarball" -C runs/carry
  cp "$carry/lanes.json" "$all/"
  echo "$carry and $all restored: $(ls "$carry" | tr '\n' ' ')"
  ;;
*) echo "mode: save, carry or restore, not $mode"; exit 1 ;;
esac
