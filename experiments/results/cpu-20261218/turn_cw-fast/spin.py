# The spin of turn_cw's fast-profile runs, from their committed metrics:
#   python experiments/results/cpu-20261218/turn_cw-fast/spin.py RUN_DIR... (from the repo root)
import pathlib
import sys

REPO = pathlib.Path(__file__).resolve().parents[4]
sys.path[:0] = [str(REPO), str(REPO / "experiments")]
from a1_brax.logger import read_metrics
from run_stats import run_stats  # the training loops' seconds per call, the learning rate's floor share

for run in sys.argv[1:]:
    rows, stats = read_metrics(run), run_stats(pathlib.Path(run))
    seconds = sum(call["seconds"] for call in stats["calls"])  # wall_time restarts at each resume
    floor = stats["learning_rate"]["at_floor_fraction"]
    peak = min(rows, key=lambda r: r["velocity/yaw_rate"])
    slip = min(rows, key=lambda r: r["reward/slip"])
    above = sum(r["ppo/kl"] > 0.01 for r in rows) / len(rows)
    print(f"## {run}\n- updates {len(rows)}, env steps {rows[-1]['env_steps']:.0f}, training loop "
          f"{seconds:.0f} s, {rows[-1]['env_steps'] / seconds:.0f} steps/s")
    print(f"- peak yaw rate {peak['velocity/yaw_rate']:.2f} rad/s at update {peak['update']}")
    print(f"- worst slip term {slip['reward/slip']:.2f} a step at update {slip['update']} "
          f"(k_c {slip['curriculum/k_c']:.2f}); velocity term at most {max(r['reward/velocity'] for r in rows):.3f}")
    print(f"- learning rate at its 1e-5 floor in {100 * floor:.1f} % of updates; KL above 0.01 in {100 * above:.1f} %")
    print("- yaw rate at updates " + ", ".join(
        f"{u}: {rows[u - 1]['velocity/yaw_rate']:.2f}" for u in (25, 50, 100, 150, 200, 250, 300, 350, 400) if u <= len(rows)))
    print(f"- last update {rows[-1]['update']}: fall rate {rows[-1]['episode/fall_rate']:.2f}, k_c {rows[-1]['curriculum/k_c']:.2f}\n")
