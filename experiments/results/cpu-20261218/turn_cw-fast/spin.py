# The spin of turn_cw's fast-profile runs, from their committed metrics:
#   python experiments/results/cpu-20261218/turn_cw-fast/spin.py RUN_DIR... (from the repo root)
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[4]))
from a1_brax.logger import read_metrics
def loop_seconds(rows):  # the training loops' seconds summed over resumes (wall_time restarts at each)
    total = previous = 0.0
    for r in rows:
        if r["wall_time"] < previous:
            total += previous
        previous = r["wall_time"]
    return total + previous


for run in sys.argv[1:]:
    rows = read_metrics(run)
    seconds = loop_seconds(rows)
    peak = min(rows, key=lambda r: r["velocity/yaw_rate"])
    slip = min(rows, key=lambda r: r["reward/slip"])
    floor = sum(r["ppo/learning_rate"] <= 1.0001e-5 for r in rows) / len(rows)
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
