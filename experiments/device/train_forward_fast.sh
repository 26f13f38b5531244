# GPU session: env throughput at 1..8192 worlds, then `forward` with the fast profile.
# Usage there: bash experiments/device/train_forward_fast.sh  (writes to $OUT)
source experiments/device/setup.sh || exit 1
python3 experiments/bench_env.py --task forward --worlds 1 100 1024 4096 8192 --steps 200 \
  --out "$OUT/env_speed.json" 2>&1 | grep -v "warp"
timeout "${TRAIN_SECONDS:-330}" python3 -m a1_brax.train --task forward --profile fast \
  --run-dir runs/forward-fast 2>&1 | grep -v "warp" | tee "$OUT/train_forward_fast.log"
cp runs/forward-fast/metrics.jsonl "$OUT/forward_fast_metrics.jsonl"
cp runs/forward-fast/policy.msgpack "$OUT/forward_fast_policy.msgpack"
cp runs/forward-fast/config.json "$OUT/forward_fast_config.json"
