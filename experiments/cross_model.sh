#!/usr/bin/env bash
# The cross-model table: every paper task's policy in native MuJoCo at full randomisation with
# pushes (k_c = 1), on both robots, N episodes each, seed 0; the turns scored with the paper's
# capped velocity term. Writes OUT/<task>-<robot>/<task>.{json,md}, skipping rows already there,
# and OUT/table.md with every row.
#   bash experiments/cross_model.sh POLICIES OUT [N]
# ROBOTS="a1" (or menagerie_a1) limits it to one robot, e.g. to run the two robots side by side.
# POLICIES: a folder of <task>.msgpack (e.g. policies), or of run directories <task>/ or <task>-*/
# whose policy.msgpack is taken.
set -euo pipefail
policies=$1 out=$2 episodes=${3:-100}
for task in forward backward turn_cw turn_ccw forward_speed; do
  for policy in "$policies/$task.msgpack" "$policies/$task/policy.msgpack" "$policies/$task"-*/policy.msgpack; do
    [ -f "$policy" ] && break
  done
  extra=(); case $task in turn_*) extra=(--set task.velocity_shape=capped);; esac
  for robot in ${ROBOTS:-a1 menagerie_a1}; do
    [ -f "$out/$task-$robot/$task.json" ] && continue
    python -m a1_brax.eval --task "$task" --checkpoint "$policy" --engine mujoco --robot "$robot" \
      --episodes "$episodes" --out "$out/$task-$robot" "${extra[@]}"
  done
done
# One table of every row written so far: the header once, then each task's row on each robot.
rows=("$out"/*/*.md)
{ head -n 2 "${rows[0]}"; for row in "${rows[@]}"; do tail -n +3 "$row"; done; } > "$out/table.md"
