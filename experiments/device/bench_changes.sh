# GPU session, issue 5: one call that measures this commit against the one before it (1f95042's
# a1_brax/train.py: the critic called once a step) on the same machine, then the paper-sized
# (100-world) runs side by side. Each step has its own timeout and the tarball is rewritten after
# each, so a call cut short keeps what it measured.
#   1. bench.py --worlds 4096 --sections raw ours (this commit: values in one batched call);
#   2. the same `ours` with 1f95042's train.py (values once a step);
#   3. bench.py --worlds 100 --rollout-steps 128 --sections ours (the paper's configuration);
#   4. CONCURRENT (5) bench_env processes at 100 worlds started together;
#   5. with BRAX=1, bench.py --worlds 4096 --sections brax.
# Usage there: bash experiments/device/bench_changes.sh
# Brings back $OUT/bench-changes.tar.gz.
source experiments/device/setup.sh || exit 1
dir=runs/device/bench-changes
rm -rf "$dir" && mkdir -p "$dir"
pack() { tar czf "$OUT/bench-changes.tar.gz" -C runs/device bench-changes; }
step() {  # name seconds command...
  local name=$1 secs=$2; shift 2
  echo "== [$SECONDS s] $name"
  mkdir -p "$dir/$name"
  timeout "$secs" "$@" --out-dir "$dir/$name" > "$dir/$name.log" 2>&1
  grep -v warp "$dir/$name.log" | grep -E "steps/s|FAILED|Error" | head -n 5
  pack
}
step ours-4096-batched 200 python3 experiments/bench.py --worlds 4096 --sections raw ours --no-split
git show 1f95042:a1_brax/train.py > a1_brax/train.py
step ours-4096-per-step 120 python3 experiments/bench.py --worlds 4096 --sections ours --no-split
git checkout -- a1_brax/train.py
step ours-100-paper 120 python3 experiments/bench.py --worlds 100 --rollout-steps 128 --updates 5 \
  --sections ours --no-split
n=${CONCURRENT:-5}
echo "== [$SECONDS s] $n concurrent bench_env processes, 100 worlds, 3000 steps"
mkdir -p "$dir/concurrent"
for i in $(seq 1 "$n"); do  # each its share of the GPU's memory (XLA preallocates 75 % by default)
  XLA_PYTHON_CLIENT_MEM_FRACTION=0.15 timeout 150 python3 experiments/bench_env.py --worlds 100 --steps 3000 \
    --out "$dir/concurrent/env-$i.json" > "$dir/concurrent/env-$i.log" 2>&1 &
done
wait
grep -h '"worlds"' "$dir"/concurrent/env-*.log
pack
if [ "${BRAX:-0}" = 1 ]; then
  step brax-4096 240 python3 experiments/bench.py --worlds 4096 --sections brax
fi
python3 - "$dir" <<'PY'
import json, pathlib, sys
d = pathlib.Path(sys.argv[1])
for f in sorted(d.glob("*/bench-*.json")):
    for row in json.loads(f.read_text())["rows"]:
        for sec in ("raw", "ours", "brax"):
            r = row.get(sec)
            if r:
                print(f"{f.parent.name:<20} {row['worlds']:>6} {sec:<5} steps/s {r.get('steps_per_s', r.get('error', r.get('skipped')))}"
                      f"  s/update {r.get('s_per_update', '-')}")
PY
