# On a GPU: MJX-JAX against MJX-Warp in one process (experiments/bench_impl.py), results under $OUT.
# Usage there:  WARP_INSTALL=<script> bash experiments/device/bench_impl.sh [bench_impl.py arguments]
# Needs the carried wheels (.whl, experiments/device/setup.sh). WARP_INSTALL names a script that,
# sourced after setup.sh, puts warp-lang into /tmp/site (the wheel is too large for one carry,
# so it arrives in parts that the script reassembles); without it, or where `import warp` then
# fails, only MJX-JAX is measured. The plan (bench_impl.py's default: raw env at 100 worlds, the
# paper's configuration, raw at 4096, the fast profile, raw at 16384 and 1024, each for both
# implementations) stops starting new measurements after 380 s (--max-seconds), so the command
# ends within 10 minutes; pass --plan ... for the items a first call did not reach.
# Brings back $OUT/bench-impl/: bench-impl-<card>-<date>.json and .md (rewritten after every
# measurement) and bench_impl.log.
source experiments/device/setup.sh || exit 1
impls=(jax)
if [ -n "${WARP_INSTALL:-}" ]; then
  source "$WARP_INSTALL" || echo "WARP_INSTALL=$WARP_INSTALL failed"
fi
if python3 -c "import warp" 2>/dev/null; then
  impls=(jax warp)
else
  echo "warp-lang does not import: MJX-JAX only"
fi
out="${OUT:-runs/device}/bench-impl"
mkdir -p "$out"
# Warp prints a line for every kernel module it compiles or loads: kept in the log, not on screen.
timeout 440 python3 experiments/bench_impl.py --impls "${impls[@]}" --max-seconds 380 --out "$out" "$@" 2>&1 \
  | tee "$out/bench_impl.log" | grep -v "^Module " | tail -n 80
