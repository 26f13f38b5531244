"""A policy's mirror image against the policy, from their `a1_brax.eval` JSON files: per pair
and engine, the difference of the means (mirror minus own) of the discounted return, the steps
and the tracked velocity, each also in standard errors of the difference
(sqrt(s1^2/n1 + s2^2/n2), as for independent samples), and the falls. Two evals of the same
`--seed` share their draws of resets, frictions, motor strengths and pushes, so their episodes
are not independent (the mirror image meets the policy's pushes, not their mirror images); the
JSON files keep no per-episode figures to pair them by.

    python experiments/mirror_compare.py --out experiments/results/mirror/compare.md \\
        MIRRORED.json=OWN.json [...]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

FIGURES = ("discounted_return", "steps", "tracked_velocity")


def _rows(path: Path) -> tuple[str, dict]:
    result = json.loads(path.read_text())
    return result["task"], {row["engine"]: row for row in result["rows"] if row["engine"] != "paper"}


def compare_rows(mirrored: dict, own: dict) -> dict:
    """{figure: (difference of means, in standard errors of the difference)} and the falls."""
    out = {}
    for name in FIGURES:
        a, b = mirrored[name], own[name]
        se = (a["std"] ** 2 / mirrored["episodes"] + b["std"] ** 2 / own["episodes"]) ** 0.5
        diff = a["mean"] - b["mean"]
        out[name] = (diff, diff / se if se > 0 else (0.0 if diff == 0 else float("inf") * diff))
    out["falls"] = (mirrored["falls"], own["falls"])
    return out


def table(pairs: list[tuple[Path, Path]]) -> str:
    lines = ["| mirror image (task) | policy (task) | engine | discounted return: mirror, own, diff (SE) "
             "| steps: mirror, own, diff (SE) | tracked velocity: mirror, own, diff (SE) | falls: mirror, own |",
             "|---|---|---|---|---|---|---|"]
    for mirrored_path, own_path in pairs:
        (m_task, m_rows), (o_task, o_rows) = _rows(mirrored_path), _rows(own_path)
        for engine in [e for e in m_rows if e in o_rows]:
            m, o = m_rows[engine], o_rows[engine]
            c = compare_rows(m, o)
            cells = [f"{m[n]['mean']:.4g}, {o[n]['mean']:.4g}, {c[n][0]:+.3g} ({c[n][1]:+.2f})" for n in FIGURES]
            lines.append(f"| {mirrored_path.parent} ({m_task}) | {own_path.parent} ({o_task}) | {engine} | "
                         + " | ".join(cells) + f" | {c['falls'][0]}, {c['falls'][1]} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pairs", nargs="+", metavar="MIRRORED.json=OWN.json")
    parser.add_argument("--out", type=Path, default=None, help="also write the table here")
    args = parser.parse_args(argv)
    pairs = []
    for pair in args.pairs:
        if "=" not in pair:
            parser.error(f"'{pair}' is not MIRRORED.json=OWN.json")
        mirrored, own = pair.split("=", 1)
        pairs.append((Path(mirrored), Path(own)))
    text = table(pairs)
    print(text, end="")
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
