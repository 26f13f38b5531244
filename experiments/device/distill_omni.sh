# GPU session, issue 8: distil the shipped specialists into one omni policy (a1_brax.distill) at
# many worlds, then score it on the five paper tasks in MJX (100 episodes each, seed 0, k_c = 1;
# the specialists' rows of the same episodes are in docs/RESULTS.md, SPECIALISTS=1 reruns them).
# Usage there: DISTILL_ARGS="--set distill.iterations=300" bash experiments/device/distill_omni.sh
# Brings back $OUT/omni-distill-gpu.tar.gz (config, metrics, final policy, logs, the comparison).
source experiments/device/setup.sh || exit 1
run=runs/device/omni-distill-gpu
rm -rf "$run" && mkdir -p runs/device
timeout "${DISTILL_SECONDS:-200}" python3 -m a1_brax.distill --profile distill --run-dir "$run" \
  --set env.num_worlds=4096 --set ppo.hidden_sizes=[512,512] --set distill.num_minibatches=8 \
  --set train.updates_per_call=50 $DISTILL_ARGS 2>&1 | grep --line-buffered -v "warp" > /tmp/distill.log
mv /tmp/distill.log "$run/distill.log"; tail -n 3 "$run/distill.log"
skip=--skip-specialists; [ "${SPECIALISTS:-0}" = 1 ] && skip=
timeout "${EVAL_SECONDS:-300}" python3 experiments/omni_vs_specialists.py --omni "$run" --engine mjx \
  --episodes "${EPISODES:-100}" $skip --out "$run/vs-specialists" 2>&1 | grep -v "warp" | tee "$run/vs-specialists.log"
tar czf "$OUT/omni-distill-gpu.tar.gz" --exclude=checkpoints --exclude=tb --exclude=policies -C runs/device omni-distill-gpu  # 512x512 snapshots would pass 16 MiB
