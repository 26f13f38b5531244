"""MJX-JAX against MJX-Warp (`env.impl`) in one process: raw env and trainer steps/s, compile times.

    python experiments/bench_impl.py --out experiments/results/<dir>     # jax and warp, 100-16384 worlds
    python experiments/bench_impl.py --impls jax warp --worlds 4 --steps 8 --updates 1 \
        --rollout-steps 4 --paper-updates 0 --set ppo.hidden_sizes=[16,16] --out /tmp/bench-impl

For every world count (in the order given) and, at each, every implementation in turn (so the
two are measured side by side on the same warm device), two sections, each guarded (an error
is recorded and the others still run):

1. `raw`: control steps/s of `jax.vmap(env.step)` inside one `lax.scan` of `--steps` steps
   (`bench.measure_raw`: random actions at the policy's initial std, randomisation and pushes
   on, auto-reset included; compile + first call timed apart from the timed second call).
2. `ours`: env steps/s of `Trainer.run` over `--updates` updates, AOT compiled, rollouts of
   `--rollout-steps` steps (`bench.measure_ours`; `--split` adds its rollout/learn split).

Then, with `--paper-updates N` (default 5; 0 skips it), for every implementation: `paper`, the
paper's configuration (100 worlds, the config's 128-step rollouts) timed over N updates by
`bench.measure_ours`, with the seconds per update and the projected wall time of
`train.num_updates` (5000) updates: time to the first update + (num_updates - N) s per update.

Writes `<out>/bench-<card>-<date>[-k].json` and `.md` after every section, so a run cut short
keeps what it measured. `--max-seconds` (default 540, for a 10-minute command) skips what is
left once exceeded; a section that has started is not interrupted.
"""

from __future__ import annotations

import argparse
import datetime
import gc
import importlib.metadata
import json
import sys
import time
from pathlib import Path

import jax

ROOT = Path(__file__).resolve().parent.parent
for path in (ROOT, ROOT / "experiments"):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

import bench  # noqa: E402  (experiments/bench.py: the timed sections and the helpers)
from a1_brax import load_config  # noqa: E402
from a1_brax.config import ALLOWED  # noqa: E402
from a1_brax.train import parse_overrides  # noqa: E402

IMPLS = ALLOWED["env.impl"]
PAPER_WORLDS = 100


def versions() -> dict:
    out = bench.versions()
    try:
        out["warp-lang"] = importlib.metadata.version("warp-lang")
    except importlib.metadata.PackageNotFoundError:
        out["warp-lang"] = None
    return out


def section_args(args, impl: str, rollout_steps: int | None = None) -> argparse.Namespace:
    """The namespace that bench.measure_raw / measure_ours read, with `env.impl = impl`."""
    return argparse.Namespace(
        task=args.task, overrides={**args.overrides, "env.impl": impl}, steps=args.steps,
        updates=args.updates, rollout_steps=rollout_steps or args.rollout_steps,
        action_std=None, no_split=not args.split, repeats=1)


def measure_paper(args, impl: str) -> dict:
    """bench.measure_ours at the paper's 100 worlds and the config's rollout length, with the
    projected wall time of the config's `train.num_updates` updates."""
    cfg = load_config(args.task, args.overrides)
    sargs = section_args(args, impl, cfg.train.rollout_steps)
    sargs.updates, sargs.no_split = args.paper_updates, True
    out = bench.measure_ours(sargs, PAPER_WORLDS)
    total = cfg.train.num_updates
    wall = out["time_to_first_update_s"] + (total - args.paper_updates) * out["s_per_update"]
    out.update(worlds=PAPER_WORLDS, num_updates=total, projected_wall_s=round(wall, 1),
               projected_wall_min=round(wall / 60, 2))
    return out


def _cell(sec: dict | None, key: str, spec: str = "{:,.0f}") -> str:
    if not sec or not sec.get("ok") or sec.get(key) is None:
        return "-"
    return spec.format(sec[key])


def _ratio(a: dict | None, b: dict | None, key: str = "steps_per_s") -> str:
    if not (a and b and a.get("ok") and b.get("ok") and b.get(key)):
        return "-"
    return f"{a[key] / b[key]:.2f}"


def markdown(result: dict) -> str:
    v = result["versions"]
    lines = [
        f"# MJX-JAX and MJX-Warp: {result['card']} ({result['date']})", "",
        f"task `{result['task']}`, {result['steps']} raw steps, {result['updates']} updates of "
        f"{result['rollout_steps']}-step rollouts, overrides `{result['overrides']}`; jax {v['jax']}, "
        f"mujoco {v['mujoco']}, mujoco-mjx {v['mujoco-mjx']}, warp-lang {v['warp-lang']}; "
        f"total {result.get('total_wall_s', '?')} s.", "",
        "| worlds | impl | raw steps/s | raw vs jax | raw compile s | ours steps/s | ours vs jax | "
        "ours/raw | ours compile s | time to first update s |",
        "|---:|:--|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    notes = []
    by_key = {(r["worlds"], r["impl"]): r for r in result["rows"]}
    for row in result["rows"]:
        raw, ours = row.get("raw"), row.get("ours")
        base = by_key.get((row["worlds"], "jax"), {})
        lines.append("| " + " | ".join([
            str(row["worlds"]), row["impl"], _cell(raw, "steps_per_s"), _ratio(raw, base.get("raw")),
            _cell(raw, "compile_plus_first_run_s", "{:.1f}"), _cell(ours, "steps_per_s"),
            _ratio(ours, base.get("ours")), _ratio(ours, raw),
            _cell(ours, "compile_s", "{:.1f}"), _cell(ours, "time_to_first_update_s", "{:.1f}"),
        ]) + " |")
        for name in ("raw", "ours"):
            notes += _note(f"{row['worlds']} worlds, {row['impl']}, {name}", row.get(name))
    if result["paper"]:
        lines += ["", f"The paper's configuration ({PAPER_WORLDS} worlds, "
                      f"{result['paper'][0].get('rollout_steps', '?')}-step rollouts), "
                      f"{result['paper_updates']} timed updates:", "",
                  "| impl | s per update | steps/s | compile s | time to first update s | "
                  "projected wall, min |", "|:--|---:|---:|---:|---:|---:|"]
        for p in result["paper"]:
            lines.append("| " + " | ".join([
                p["impl"], _cell(p, "s_per_update", "{:.4f}"), _cell(p, "steps_per_s"),
                _cell(p, "compile_s", "{:.1f}"), _cell(p, "time_to_first_update_s", "{:.1f}"),
                _cell(p, "projected_wall_min", "{:.1f}")]) + " |")
            notes += _note(f"paper, {p['impl']}", p)
    lines += ["", "raw: vmap(env.step) in lax.scan (bench.measure_raw); ours: Trainer.run, env "
              "steps/s after its AOT compile (bench.measure_ours); vs jax: this row over the "
              "MJX-JAX row of the same world count; projected wall: time to the first update + "
              "the remaining updates at the timed rate."]
    if notes:
        lines += ["", "Notes:"] + notes
    return "\n".join(lines) + "\n"


def _note(what: str, sec: dict | None) -> list[str]:
    if not sec:
        return []
    if sec.get("skipped"):
        return [f"- {what}: skipped ({sec['skipped']})"]
    if not sec.get("ok"):
        return [f"- {what}: **error** `{sec.get('error', '')[:300]}`"]
    return []


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--impls", nargs="+", choices=IMPLS, default=list(IMPLS))
    p.add_argument("--worlds", type=int, nargs="+", default=[100, 1024, 4096, 16384])
    p.add_argument("--steps", type=int, default=100, help="raw env: control steps per timed call")
    p.add_argument("--updates", type=int, default=3, help="ours: updates per timed call")
    p.add_argument("--rollout-steps", type=int, default=32, help="ours: train.rollout_steps")
    p.add_argument("--split", action="store_true", help="ours: also time _rollout and _learn alone")
    p.add_argument("--paper-updates", type=int, default=5,
                   help="timed updates of the paper configuration (100 worlds, the config's rollouts); 0 skips it")
    p.add_argument("--task", default="forward")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="config override applied through load_config, e.g. ppo.hidden_sizes=[16,16]")
    p.add_argument("--max-seconds", type=float, default=540.0,
                   help="skip the remaining sections after this many seconds (0: no limit)")
    p.add_argument("--out", type=Path, default=ROOT / "experiments" / "results")
    args = p.parse_args(argv)
    args.overrides = parse_overrides(args.overrides)
    if "env.impl" in args.overrides:
        p.error("--set env.impl: choose the implementations with --impls")
    for impl in args.impls:
        load_config(args.task, {**args.overrides, "env.impl": impl})  # fail fast on a bad --set

    card = bench.card_name()
    date = datetime.date.today().isoformat()
    args.out.mkdir(parents=True, exist_ok=True)
    json_path, md_path = bench.output_paths(args.out, card, date)
    result = {
        "card": card, "platform": jax.devices()[0].platform, "date": date,
        "started": datetime.datetime.now().isoformat(timespec="seconds"),
        "argv": sys.argv[1:] if argv is None else argv, "task": args.task, "impls": args.impls,
        "worlds": args.worlds, "steps": args.steps, "updates": args.updates,
        "rollout_steps": args.rollout_steps, "paper_updates": args.paper_updates,
        "overrides": args.overrides, "max_seconds": args.max_seconds,
        "versions": versions(), "git": bench.git_state(), "rows": [], "paper": [],
    }
    t_start = time.perf_counter()

    def save():
        result["total_wall_s"] = round(time.perf_counter() - t_start, 1)
        json_path.write_text(json.dumps(result, indent=2) + "\n")
        md_path.write_text(markdown(result))

    def run_section(label: str, fn, *a) -> dict:
        elapsed = time.perf_counter() - t_start
        if args.max_seconds and elapsed > args.max_seconds:
            print(f"[{label}] skipped (max seconds)", flush=True)
            return {"skipped": f"--max-seconds {args.max_seconds:g} exceeded ({elapsed:.0f} s)"}
        print(f"[{label}] ...", flush=True)
        sec = bench.guarded(fn, *a)
        if sec.get("ok"):
            print(f"  {sec.get('steps_per_s', '-')} steps/s ({sec['section_wall_s']} s)", flush=True)
        return sec

    print(f"bench_impl on {card}, impls {args.impls}, worlds {args.worlds} -> {json_path}", flush=True)
    for num_worlds in args.worlds:
        for impl in args.impls:
            row = {"worlds": num_worlds, "impl": impl}
            result["rows"].append(row)
            for name, fn in (("raw", bench.measure_raw), ("ours", bench.measure_ours)):
                row[name] = run_section(f"{num_worlds} worlds, {impl}, {name}", fn,
                                        section_args(args, impl), num_worlds)
                save()
            jax.clear_caches()
            gc.collect()
    if args.paper_updates > 0:
        for impl in args.impls:
            sec = run_section(f"paper, {impl}", measure_paper, args, impl)
            result["paper"].append({"impl": impl, **sec})
            save()
            jax.clear_caches()
            gc.collect()
    save()
    print(f"wrote {json_path} and {md_path}\n", flush=True)
    print(markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
