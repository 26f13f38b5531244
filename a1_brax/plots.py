"""Learning curves of a run: `a1-plots RUN_DIR [--out FILE.png]` (or `python -m a1_brax.plots`)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from a1_brax import __version__, rewards, runfiles
from a1_brax.cli_errors import ArgumentParser, UserError, cli, path_argument
from a1_brax.logger import read_metrics


def learning_curves(records: list[dict], out_png: Path, title: str = "") -> Path:
    """Writes a 2x3 figure: return, episode length, tracked velocity, fall rate, k_c and
    learning rate (a distillation run: teacher share and imitation loss), and the per-term
    rewards, all against env steps."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.array([r["env_steps"] for r in records]) / 1e6
    col = lambda k: np.array([r.get(k, np.nan) for r in records])
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5))
    panels = [
        ("episode/return", "episode return (undiscounted)"),
        ("episode/length", "episode length (steps)"),
        ("velocity/tracked", "tracked velocity (m/s or rad/s)"),
        ("episode/fall_rate", "fraction of episodes ending in a fall"),
    ]
    for ax, (key, label) in zip(axes.flat, panels):
        y = col(key)
        if key.startswith("episode/"):
            y = np.where(col("episode/count") > 0, y, np.nan)
        ax.plot(steps, y, lw=1)
        ax.set_title(label, fontsize=10)
    ax = axes.flat[4]
    if "distill/loss" in records[0]:  # a distillation run (a1_brax.distill)
        ax.plot(steps, col("distill/teacher_probability"), label="beta")
        ax2 = ax.twinx()
        ax2.semilogy(steps, col("distill/loss"), color="tab:red", lw=0.8, label="imitation loss")
        ax.set_title("teacher share beta (left), imitation loss (right)", fontsize=10)
    else:
        ax.plot(steps, col("curriculum/k_c"), label="k_c")
        ax2 = ax.twinx()
        ax2.semilogy(steps, col("ppo/learning_rate"), color="tab:red", lw=0.8, label="learning rate")
        ax.set_title("curriculum k_c (left), learning rate (right)", fontsize=10)
    ax = axes.flat[5]
    for term in rewards.TERMS:
        ax.plot(steps, col(f"reward/{term}"), lw=0.8, label=term)
    ax.set_title("reward terms per step (weighted)", fontsize=10)
    ax.legend(fontsize=6, ncol=2)
    for ax in axes.flat:
        ax.set_xlabel("env steps (millions)", fontsize=8)
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out_png = runfiles.save_figure(fig, Path(out_png), dpi=110)
    plt.close(fig)
    return out_png


@cli
def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(description=__doc__)
    parser.add_argument("run_dir", type=path_argument)
    parser.add_argument("--out", type=path_argument, default=None)
    parser.add_argument("--version", action="version", version=f"a1_brax {__version__}")
    args = parser.parse_args(argv)
    records = read_metrics(args.run_dir)  # none, a bad line or both plain and gzipped: one error line
    if not records:
        raise UserError(f"{args.run_dir} has no metrics yet (no chunk of updates has finished); try again later")
    out = args.out or args.run_dir / "curves.png"
    runfiles.ensure_writable_dir(out.parent, "--out")
    out = learning_curves(records, out, str(args.run_dir))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
