# How much of a policy's return the pushes cost: evaluate one policy (100 MJX episodes, k_c = 1,
# seed 0, deterministic) under push forces of 0-1000 N and torques of 0 and 100 N m, all other
# randomisation as trained, then tabulate with experiments/seed_table.py.
# Usage: bash experiments/push_sweep.sh TASK OUT_DIR [POLICY]   (POLICY: policies/TASK.msgpack)
#   bash experiments/push_sweep.sh forward experiments/results/push/sweep/forward
set -e
task=$1; out=$2; policy=${3:-policies/$task.msgpack}
mkdir -p "$out"
specs=("1000 100" "1000 0" "0 100" "750 100" "500 100" "250 100" "0 0")
args=()
for spec in "${specs[@]}"; do
  set -- $spec
  name=F$1-T$2
  python -m a1_brax.eval --task "$task" --checkpoint "$policy" --episodes 100 --engine mjx \
    --compare-paper --set randomization.push_force=$1 --set randomization.push_torque=$2 \
    --out "$out/$name"
  args+=("$name=$out/$name/$task.json")
done
python -m a1_brax.eval --task "$task" --checkpoint "$policy" --episodes 100 --engine mjx \
  --compare-paper --set randomization.enabled=false --out "$out/norand"
args+=("norand=$out/norand/$task.json")
python experiments/seed_table.py --out "$out/table" "${args[@]}"
