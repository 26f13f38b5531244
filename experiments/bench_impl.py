"""MJX-JAX against MJX-Warp (`env.impl`) in one process: the raw env, compile times, our trainer.

    python experiments/bench_impl.py --out experiments/results/bench/impl          # on a GPU
    python experiments/bench_impl.py --impls jax --plan raw:4 paper fast --steps 4 --updates 1 \
        --paper-worlds 4 --fast-worlds 8 --rollout-steps 4 --set ppo.hidden_sizes=[16,16] \
        --out /tmp/bench-impl                                                       # a CPU smoke run

The plan (`--plan`, default `raw:100 paper raw:4096 fast raw:16384 raw:1024`, the measurements
that matter most first) runs in order, each item for every implementation of `--impls` in turn,
so that the two are measured side by side on the same warm device:

- `raw:N`: `bench.measure_raw` at N worlds: control steps/s of `jax.vmap(env.step)` inside one
  `lax.scan` of `--steps` steps (Gaussian actions at the policy's initial std; randomisation,
  pushes and auto-reset on); its compile and first call are timed apart from the timed call.
- `paper`: our trainer (`bench.measure_ours`, `Trainer.run` AOT compiled, `--updates` updates
  timed after a first call) on the task's config as it stands, the paper's: 100 worlds
  (`--paper-worlds`), the config's 128-step rollouts; the seconds per update and the projected
  wall time of the config's `train.num_updates` (5000) updates: the time to the first update
  (make_train, init, compile, first call) plus the other updates at the timed rate (no
  checkpoints, logging or evaluation counted).
- `fast`: the same on the `fast` profile: 4096 worlds (`--fast-worlds`), its 32-step rollouts,
  4 epochs of 8 minibatches, 400 updates projected.

`--rollout-steps` replaces the rollout length of `paper` and `fast` (for small smoke runs).
The first MJX-Warp item also compiles Warp's kernels, which Warp then keeps in its kernel cache
(later items and runs load them). Writes `<out>/bench-impl-<card>-<date>[-k].json` and `.md`
after every measurement, so a run cut short keeps what it measured. `--max-seconds` (default
400) skips what is left of the plan once exceeded; a measurement that has started is not
interrupted.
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

import bench  # noqa: E402  (experiments/bench.py, beside this script: the timed sections and the helpers)
from a1_brax import backend, load_config  # noqa: E402
from a1_brax.robot import load_mj_model  # noqa: E402
from a1_brax.config import parse_overrides  # noqa: E402

DEFAULT_PLAN = ("raw:100", "paper", "raw:4096", "fast", "raw:16384", "raw:1024")
TRAINER_ITEMS = {"paper": None, "fast": "fast"}  # plan item: its profile


def parse_item(item: str) -> tuple[str, int | None]:
    """("raw", N) for "raw:N", (item, None) for a trainer item; ValueError otherwise."""
    if item in TRAINER_ITEMS:
        return item, None
    kind, _, worlds = item.partition(":")
    if kind == "raw" and worlds.isdigit() and int(worlds) > 0:
        return "raw", int(worlds)
    raise ValueError(f"plan item {item!r}: expected raw:<worlds>, {' or '.join(TRAINER_ITEMS)}")


def versions() -> dict:
    out = bench.versions()
    try:
        out["warp-lang"] = importlib.metadata.version("warp-lang")
    except importlib.metadata.PackageNotFoundError:
        out["warp-lang"] = None
    return out


def capacities(args) -> dict:
    """The contact and constraint-row bounds of one world (backend.py) that size MJX-Warp's
    buffers: `naconmax` = worlds x contacts, `njmax` = rows."""
    m = load_mj_model(load_config(args.task, args.overrides).env)
    return {"contacts_per_world": backend.contact_capacity(m), "njmax": backend.constraint_capacity(m)}


def raw_args(args, impl: str) -> argparse.Namespace:
    """The namespace bench.measure_raw reads: the task's config with `env.impl = impl`."""
    cfg = load_config(args.task, args.overrides)
    return argparse.Namespace(task=args.task, overrides={**args.overrides, "env.impl": impl},
                              profile=None, steps=args.steps, action_std=None,
                              rollout_steps=cfg.train.rollout_steps)


def measure_trainer(args, impl: str, item: str) -> dict:
    """bench.measure_ours on the plan item's config (`paper`: the task's; `fast`: the profile),
    with the projected wall time of its `train.num_updates` updates."""
    profile = TRAINER_ITEMS[item]
    overrides = {**args.overrides, "env.impl": impl}
    cfg = load_config(args.task, overrides, profile)
    worlds = (args.paper_worlds if item == "paper" else args.fast_worlds) or cfg.env.num_worlds
    sargs = argparse.Namespace(task=args.task, overrides=overrides, profile=profile,
                               updates=args.updates, rollout_steps=args.rollout_steps or cfg.train.rollout_steps,
                               no_split=True, repeats=1)
    out = bench.measure_ours(sargs, worlds)
    total = cfg.train.num_updates
    wall = out["time_to_first_update_s"] + (total - args.updates) * out["s_per_update"]
    out.update(worlds=worlds, profile=profile, num_updates=total, projected_wall_s=round(wall, 1),
               projected_wall_min=round(wall / 60, 2))
    return out


def _cell(sec: dict | None, key: str, spec: str = "{:,.0f}") -> str:
    if not sec or not sec.get("ok") or sec.get(key) is None:
        return "-"
    return spec.format(sec[key])


def _ratio(a: dict | None, b: dict | None, key: str = "steps_per_s") -> str:
    if not (a and b and a.get("ok") and b.get("ok") and a.get(key) and b.get(key)):
        return "-"
    return f"{a[key] / b[key]:.2f}"


def _note(what: str, sec: dict) -> list[str]:
    if sec.get("skipped"):
        return [f"- {what}: skipped ({sec['skipped']})"]
    if not sec.get("ok"):
        return [f"- {what}: **error** `{sec.get('error', '')[:300]}`"]
    return []


def markdown(result: dict) -> str:
    v = result["versions"]
    rows = result["rows"]
    lines = [
        f"# MJX-JAX and MJX-Warp: {result['card']} ({result['date']})", "",
        f"task `{result['task']}`, overrides `{result['overrides']}`; jax {v['jax']}, mujoco "
        f"{v['mujoco']}, mujoco-mjx {v['mujoco-mjx']}, warp-lang {v['warp-lang']}; MJX-Warp buffers "
        f"{result['capacities']['contacts_per_world']} contacts a world, njmax "
        f"{result['capacities']['njmax']}; total {result.get('total_wall_s', '?')} s.", "",
        f"Raw env ({result['steps']} control steps a timed call):", "",
        "| worlds | impl | steps/s | vs jax | ms per control step | compile + first call s |",
        "|---:|:--|---:|---:|---:|---:|",
    ]
    by_key = {(r["item"], r["impl"]): r for r in rows}
    notes = []
    for r in rows:
        if r["kind"] != "raw":
            continue
        base = by_key.get((r["item"], "jax"))
        lines.append("| " + " | ".join([
            str(r["worlds"]), r["impl"], _cell(r, "steps_per_s"), _ratio(r, base),
            _cell(r, "ms_per_control_step", "{:.3f}"), _cell(r, "compile_plus_first_run_s", "{:.1f}")]) + " |")
        notes += _note(f"raw, {r['worlds']} worlds, {r['impl']}", r)
    lines += ["", f"Our trainer ({result['updates']} timed updates after the first call):", "",
              "| config | worlds x steps | impl | s per update | steps/s | vs jax | of raw | compile s "
              "| time to first update s | projected wall, min (updates) |",
              "|:--|---:|:--|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if r["kind"] == "raw":
            continue
        base = by_key.get((r["item"], "jax"))
        raw = by_key.get((f"raw:{r.get('worlds')}", r["impl"]))
        shape = f"{r['worlds']} x {r['rollout_steps']}" if r.get("ok") else "-"
        lines.append("| " + " | ".join([
            r["item"], shape, r["impl"], _cell(r, "s_per_update", "{:.4f}"), _cell(r, "steps_per_s"),
            _ratio(r, base), _ratio(r, raw), _cell(r, "compile_s", "{:.1f}"),
            _cell(r, "time_to_first_update_s", "{:.1f}"),
            _cell(r, "projected_wall_min", "{:.1f}") + (f" ({r['num_updates']})" if r.get("ok") else "")]) + " |")
        notes += _note(f"{r['item']}, {r['impl']}", r)
    lines += ["", "vs jax: this row over the MJX-JAX row of the same item; of raw: the trainer's "
              "steps/s over the raw env's at the same world count (where measured); projected "
              "wall: time to the first update + the remaining updates at the timed rate."]
    if notes:
        lines += ["", "Notes:"] + notes
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--impls", nargs="+", choices=backend.IMPLS, default=list(backend.IMPLS))
    p.add_argument("--plan", nargs="+", default=list(DEFAULT_PLAN),
                   help="items in order: raw:<worlds>, paper, fast (default: %(default)s)")
    p.add_argument("--steps", type=int, default=100, help="raw: control steps per timed call")
    p.add_argument("--updates", type=int, default=5, help="paper, fast: updates per timed call")
    p.add_argument("--paper-worlds", type=int, default=None, help="paper: worlds (default: the config's, 100)")
    p.add_argument("--fast-worlds", type=int, default=None, help="fast: worlds (default: the profile's, 4096)")
    p.add_argument("--rollout-steps", type=int, default=None,
                   help="paper, fast: rollout steps (default: the config's, 128 and 32)")
    p.add_argument("--task", default="forward")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="config override for every item, e.g. ppo.hidden_sizes=[16,16]")
    p.add_argument("--max-seconds", type=float, default=400.0,
                   help="skip the rest of the plan after this many seconds (0: no limit)")
    p.add_argument("--out", type=Path, default=ROOT / "experiments" / "results" / "bench")
    args = p.parse_args(argv)
    args.overrides = parse_overrides(args.overrides)
    if "env.impl" in args.overrides:
        p.error("--set env.impl: choose the implementations with --impls")
    try:
        plan = [(item, *parse_item(item)) for item in args.plan]
    except ValueError as err:
        p.error(str(err))
    for impl in args.impls:  # fail fast on a bad --set, a missing warp-lang
        load_config(args.task, {**args.overrides, "env.impl": impl})
        if impl == "warp" and not backend.warp_installed():
            p.error('--impls warp: warp-lang does not import (pip install -e ".[warp]")')

    card = bench.card_name()
    date = datetime.date.today().isoformat()
    args.out.mkdir(parents=True, exist_ok=True)
    json_path, md_path = bench.output_paths(args.out, f"impl-{card}", date)
    result = {
        "card": card, "platform": jax.devices()[0].platform, "date": date,
        "started": datetime.datetime.now().isoformat(timespec="seconds"),
        "argv": sys.argv[1:] if argv is None else argv, "task": args.task, "impls": args.impls,
        "plan": args.plan, "steps": args.steps, "updates": args.updates,
        "overrides": args.overrides, "max_seconds": args.max_seconds, "capacities": capacities(args),
        "versions": versions(), "git": bench.git_state(), "rows": [],
    }
    t_start = time.perf_counter()

    def save():
        result["total_wall_s"] = round(time.perf_counter() - t_start, 1)
        json_path.write_text(json.dumps(result, indent=2) + "\n")
        md_path.write_text(markdown(result))

    print(f"bench_impl on {card}, impls {args.impls}, plan {args.plan} -> {json_path}", flush=True)
    for item, kind, worlds in plan:
        for impl in args.impls:
            label = f"{item}, {impl}"
            elapsed = time.perf_counter() - t_start
            if args.max_seconds and elapsed > args.max_seconds:
                print(f"[{label}] skipped (max seconds)", flush=True)
                sec = {"ok": False, "skipped": f"--max-seconds {args.max_seconds:g} exceeded ({elapsed:.0f} s)"}
            else:
                print(f"[{label}] ...", flush=True)
                if kind == "raw":
                    sec = bench.guarded(bench.measure_raw, raw_args(args, impl), worlds)
                else:
                    sec = bench.guarded(measure_trainer, args, impl, item)
                if sec.get("ok"):
                    print(f"  {sec.get('steps_per_s', '-')} steps/s ({sec['section_wall_s']} s)", flush=True)
            row = {"item": item, "kind": kind, "impl": impl, **sec}
            if kind == "raw":
                row["worlds"] = worlds
            result["rows"].append(row)
            save()
            jax.clear_caches()
            gc.collect()
    save()
    print(f"wrote {json_path} and {md_path}\n", flush=True)
    print(markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
