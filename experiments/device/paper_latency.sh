# On a GPU, for the paper's configuration: where the 100-world control step's latency
# goes, and what the solver settings and XLA's command buffers buy. One process per variant (XLA
# flags are read at start-up):
#   raw:  experiments/bench_env.py at 100 and 500 worlds (ms per control step, 200 steps);
#   ours: experiments/bench.py --sections ours at 100 worlds, 128-step rollouts (s per update of
#         the paper's configuration), for the variants marked "+ours".
# Usage there: bash experiments/device/paper_latency.sh
# Brings back $OUT/paper-latency.tar.gz (every JSON and log, re-packed after each variant) and
# prints a summary table last. On an H100 each variant takes 60-80 s (raw) plus 60 s (ours): the
# whole list does not fit one 10-minute call.
source experiments/device/setup.sh || exit 1
dir=runs/device/paper-latency
rm -rf "$dir" && mkdir -p "$dir"
base_flags="$XLA_FLAGS"
cmdbuf="--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE"
# name | --set overrides | extra XLA flags | also time our trainer
variants=(
  "it4ls8|env.solver_iterations=4 env.ls_iterations=8||ours"
  "it4ls4|env.solver_iterations=4 env.ls_iterations=4||ours"
  "it3ls4|env.solver_iterations=3 env.ls_iterations=4||"
  "it1ls4|env.solver_iterations=1 env.ls_iterations=4||"
  "it4ls4-cmdbuf|env.solver_iterations=4 env.ls_iterations=4|$cmdbuf|ours"
)
for v in "${variants[@]}"; do
  IFS='|' read -r name sets flags ours <<< "$v"
  set_args=(); for s in $sets; do set_args+=(--set "$s"); done
  export XLA_FLAGS="$(echo $base_flags $flags)"
  echo "== $name: ${set_args[*]} $flags"
  timeout 120 python3 experiments/bench_env.py --worlds 100 500 --steps 200 "${set_args[@]}" \
    --out "$dir/raw-$name.json" 2>&1 | grep -v warp | tail -n 4 | tee "$dir/raw-$name.log"
  if [ -n "$ours" ]; then
    mkdir -p "$dir/ours-$name"
    timeout 150 python3 experiments/bench.py --worlds 100 --rollout-steps 128 --updates 5 \
      --sections ours --no-split "${set_args[@]}" --max-seconds 140 --out-dir "$dir/ours-$name" \
      2>&1 | grep -v warp | tail -n 3 | tee "$dir/ours-$name.log"
  fi
  tar czf "$OUT/paper-latency.tar.gz" -C runs/device paper-latency
done
tar czf "$OUT/paper-latency.tar.gz" -C runs/device paper-latency
python3 - "$dir" <<'EOF'
import json, pathlib, sys
d = pathlib.Path(sys.argv[1])
print(f"{'variant':<16} {'ms/step @100':>13} {'ms/step @500':>13} {'s/update (paper)':>17}")
for raw in sorted(d.glob("raw-*.json")):
    name = raw.stem[4:]
    rows = {r["worlds"]: r["ms_per_control_step"] for r in json.loads(raw.read_text())["rows"]}
    ours = next((d / f"ours-{name}").glob("bench-*.json"), None) if (d / f"ours-{name}").exists() else None
    s = "-"
    if ours:
        sec = json.loads(ours.read_text())["rows"][0].get("ours", {})
        s = sec.get("s_per_update", sec.get("error", "-"))
    print(f"{name:<16} {rows.get(100, '-'):>13} {rows.get(500, '-'):>13} {str(s):>17}")
EOF
