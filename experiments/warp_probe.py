"""What MJX-Warp (`env.impl = "warp"`) runs of the A1's physics, against MJX-JAX and native MuJoCo.

    python experiments/warp_probe.py --out experiments/results/<dir>/warp_probe

Physics only (`mjx.step` on the A1 scene, no environment), three sections, written to
`<out>.json` and `<out>.md` after each:

1. `timing`: for each implementation and `--worlds`, a jitted `jax.vmap` over worlds of one
   `lax.scan` of `--steps` substeps (PD law towards the standing pose, a per-world random joint
   velocity at the start), data from `backend.make_data`: compile + first call, then the mean
   of two timed calls (ms per substep); the largest |qpos - MJX-JAX's| at the end.
2. `features`: variants of the scene with three extra free bodies on the floor (a capsule; a
   box with its own priority, solimp and solref; a condim-4 cylinder): pyramidal and elliptic
   cones, and the feet at condim 6 with friction loss on the leg joints. `--feature-steps`
   substeps from the same start in native MuJoCo and each implementation: |qpos - native|.
3. `sensors`: per implementation, whether `mjx.put_model` takes each sensor of `SENSORS` (alone
   in the scene), then 10 jitted `mjx.step`s of the scene with all the sensors it took (one at
   a time where that fails): the largest |sensordata - native| of each, or the step's error.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import traceback
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

import bench  # noqa: E402  (experiments/bench.py, beside this script: card name, versions)
from a1_brax import backend, robot  # noqa: E402
from a1_brax.config import load_config  # noqa: E402

BODIES = (  # three free bodies resting on the floor, one per plane collider the A1 does not use
    '<body name="capsule" pos="1 0 0.029"><freejoint/><geom type="capsule" size="0.03 0.1" '
    'euler="0 1.5708 0" contype="0" conaffinity="1"/></body>'
    '<body name="box" pos="1.5 0 0.049"><freejoint/><geom type="box" size="0.05 0.05 0.05" '
    'contype="0" conaffinity="1" priority="1" solimp="0.9 0.95 0.001 0.5 2" solref="0.01 1"/></body>'
    '<body name="cylinder" pos="2 0 0.049"><freejoint/><geom type="cylinder" size="0.05 0.05" '
    'contype="0" conaffinity="1" condim="4"/></body>')
_CONTACT = '<contact name="s" geom1="FR_foot" geom2="floor" num="1" '
SENSORS = {  # name: MJCF (the site FR_touch is a 2.5 cm sphere at the FR foot centre)
    "framequat": '<framequat name="s" objtype="body" objname="trunk"/>',
    "framelinvel": '<framelinvel name="s" objtype="body" objname="trunk"/>',
    "frameangvel": '<frameangvel name="s" objtype="body" objname="trunk"/>',
    "framepos": '<framepos name="s" objtype="site" objname="FR_foot"/>',
    "gyro": '<gyro name="s" site="imu"/>',
    "velocimeter": '<velocimeter name="s" site="imu"/>',
    "accelerometer": '<accelerometer name="s" site="imu"/>',
    "subtreecom": '<subtreecom name="s" body="trunk"/>',
    "jointpos": '<jointpos name="s" joint="FR_calf_joint"/>',
    "jointvel": '<jointvel name="s" joint="FR_calf_joint"/>',
    "actuatorfrc": '<actuatorfrc name="s" actuator="FR_calf"/>',
    "touch": '<touch name="s" site="FR_touch"/>',
    "force": '<force name="s" site="FR_touch"/>',
    "contact geom-geom found force, mindist": _CONTACT + 'data="found force" reduce="mindist"/>',
    "contact geom-geom found force, maxforce": _CONTACT + 'data="found force" reduce="maxforce"/>',
    "contact geom-geom found force, netforce": _CONTACT + 'data="found force" reduce="netforce"/>',
    "contact geom-geom found force, mindist, nsample 1": _CONTACT + 'nsample="1" data="found force" reduce="mindist"/>',
    "contact geom-geom all data, mindist": _CONTACT + 'data="found force torque dist pos normal tangent" reduce="mindist"/>',
    "contact body-geom found force": '<contact name="s" body1="FR_calf" geom2="floor" num="1" data="found force" reduce="mindist"/>',
    "contact site found force": '<contact name="s" site="FR_touch" num="1" data="found force" reduce="mindist"/>',
    "contact subtree-geom found": '<contact name="s" subtree1="trunk" geom2="floor" num="1" data="found" reduce="mindist"/>',
}


def scene(cone: str = "pyramidal", bodies: str = "", sensor: str = "") -> mujoco.MjModel:
    """The A1 scene (robot.scene_path("a1")) with a touch site on the FR foot, `bodies` added to the
    world, `sensor` as its one sensor and the friction cone `cone`."""
    spec = mujoco.MjSpec.from_file(str(robot.scene_path("a1")))
    spec.body("FR_calf").add_site(name="FR_touch", pos=[0, 0, -0.2], size=[0.025, 0, 0])
    spec.option.cone = getattr(mujoco.mjtCone, f"mjCONE_{cone.upper()}")
    spec.compile()
    xml = spec.to_xml().replace("</worldbody>", bodies + "</worldbody>", 1)
    if sensor:
        xml = xml.replace("</mujoco>", f"<sensor>{sensor}</sensor></mujoco>")
    model = mujoco.MjModel.from_xml_string(xml)
    model.actuator_ctrllimited[:] = 0  # as robot.load_mj_model
    return model


def start_qpos(m: mujoco.MjModel) -> np.ndarray:
    """The standing pose a little above the floor (it drops onto its feet)."""
    qpos = m.qpos0.copy()
    qpos[2] = 0.27
    qpos[7:19] = robot.STANDING_POSE
    return qpos


def native_run(m: mujoco.MjModel, steps: int) -> mujoco.MjData:
    d = mujoco.MjData(m)
    d.qpos[:] = start_qpos(m)
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return d


def mjx_run(m: mujoco.MjModel, impl: str, steps: int) -> mjx.Data:
    model = backend.put_model(m, impl)
    data = backend.make_data(m, impl, 1).replace(qpos=jnp.asarray(start_qpos(m), jnp.float32))
    run = jax.jit(lambda d: jax.lax.fori_loop(0, steps, lambda i, d: mjx.step(model, d), d))
    return jax.block_until_ready(run(data))


def _error(err: Exception) -> str:
    return f"{type(err).__name__}: {err}"[:300]


def measure_timing(impl: str, worlds: int, steps: int, m: mujoco.MjModel, kp: float, kd: float) -> dict:
    model = backend.put_model(m, impl)
    data0 = backend.make_data(m, impl, worlds).replace(qpos=jnp.asarray(start_qpos(m), jnp.float32))
    target = jnp.asarray(robot.STANDING_POSE)

    def world(key):
        d = data0.replace(qvel=data0.qvel.at[6:].set(jax.random.normal(key, (12,))))

        def body(d, _):
            tau = kp * (target - d.qpos[7:]) - kd * d.qvel[6:]
            return mjx.step(model, d.replace(ctrl=jnp.clip(tau, -robot.TORQUE_LIMIT, robot.TORQUE_LIMIT))), None

        return jax.lax.scan(body, d, None, length=steps)[0].qpos

    run = jax.jit(jax.vmap(world))
    keys = jax.random.split(jax.random.PRNGKey(0), worlds)
    t0 = time.perf_counter()
    qpos = jax.block_until_ready(run(keys))
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(2):
        qpos = jax.block_until_ready(run(keys))
    run_s = (time.perf_counter() - t0) / 2
    return {"impl": impl, "worlds": worlds, "steps": steps, "compile_plus_first_s": round(compile_s, 2),
            "run_s": round(run_s, 4), "ms_per_substep": round(1e3 * run_s / steps, 3),
            "world_substeps_per_s": round(worlds * steps / run_s, 1), "qpos": np.asarray(qpos)}


def markdown(result: dict) -> str:
    v = result["versions"]
    lines = [f"# MJX-Warp probe: {result['card']} ({result['date']})", "",
             f"jax {v['jax']}, mujoco {v['mujoco']}, mujoco-mjx {v['mujoco-mjx']}, "
             f"warp-lang {v['warp-lang']}; jax_enable_x64 {result['x64']}.", "",
             "## Timing (physics substeps, vmap over worlds in one lax.scan)", "",
             "| impl | worlds | compile + first call s | ms per substep | world-substeps/s | max abs qpos - jax |",
             "|:--|---:|---:|---:|---:|---:|"]
    for r in result["timing"]:
        if "error" in r:
            lines.append(f"| {r['impl']} | {r['worlds']} | error: `{r['error'][:120]}` | | | |")
        else:
            lines.append(f"| {r['impl']} | {r['worlds']} | {r['compile_plus_first_s']:.1f} | {r['ms_per_substep']:.2f} "
                         f"| {r['world_substeps_per_s']:,.0f} | {r.get('qpos_vs_jax', '-')} |")
    lines += ["", "## Model features (max abs qpos - native MuJoCo)", "",
              "| variant | " + " | ".join(result["impls"]) + " |", "|:--|" + "---:|" * len(result["impls"])]
    for name, row in result["features"].items():
        lines.append(f"| {name} | " + " | ".join(str(row.get(i, "-")) for i in result["impls"]) + " |")
    lines += ["", "## Sensors (put_model / step; max abs sensordata - native MuJoCo)", "",
              "| sensor | " + " | ".join(result["impls"]) + " |", "|:--|" + ":--|" * len(result["impls"])]
    for name, row in result["sensors"].items():
        lines.append(f"| {name} | " + " | ".join(str(row.get(i, "-")).replace("|", "/") for i in result["impls"]) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--impls", nargs="+", choices=backend.IMPLS, default=list(backend.IMPLS))
    p.add_argument("--worlds", type=int, nargs="+", default=[4, 32])
    p.add_argument("--steps", type=int, default=20, help="timing: substeps per call")
    p.add_argument("--feature-steps", type=int, default=20)
    p.add_argument("--sections", nargs="+", choices=("timing", "features", "sensors"),
                   default=["timing", "features", "sensors"])
    p.add_argument("--out", type=Path, required=True, help="output path without suffix")
    args = p.parse_args(argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    versions = bench.versions()
    try:
        from importlib.metadata import version
        versions["warp-lang"] = version("warp-lang")
    except Exception:  # noqa: BLE001
        versions["warp-lang"] = None
    result = {"card": bench.card_name(), "date": time.strftime("%Y-%m-%d"), "impls": args.impls,
              "x64": bool(jax.config.jax_enable_x64), "argv": sys.argv[1:] if argv is None else argv,
              "versions": versions, "git": bench.git_state(), "timing": [], "features": {}, "sensors": {}}

    def save():
        timing = [{k: v for k, v in r.items() if k != "qpos"} for r in result["timing"]]
        args.out.with_suffix(".json").write_text(json.dumps({**result, "timing": timing}, indent=2) + "\n")
        args.out.with_suffix(".md").write_text(markdown(result))

    env_cfg = load_config("forward").env
    if "timing" in args.sections:
        m = robot.load_mj_model(env_cfg)
        for worlds in args.worlds:
            base = None
            for impl in args.impls:
                print(f"[timing {impl} {worlds}]", flush=True)
                try:
                    r = measure_timing(impl, worlds, args.steps, m, env_cfg.kp, env_cfg.kd)
                    base = r["qpos"] if impl == "jax" else base
                    if base is not None:
                        r["qpos_vs_jax"] = f"{np.abs(r['qpos'] - base).max():.1e}"
                except Exception as err:  # noqa: BLE001
                    r = {"impl": impl, "worlds": worlds, "error": _error(err), "traceback": traceback.format_exc()[-2000:]}
                print(f"  {({k: v for k, v in r.items() if k not in ('qpos', 'traceback')})}", flush=True)
                result["timing"].append(r)
                save()
    if "features" in args.sections:
        variants = {"pyramidal cone": {}, "elliptic cone": {"cone": "elliptic"},
                    "feet condim 6, leg frictionloss 0.05": {"condim6": True}}
        for name, kw in variants.items():
            m = scene(kw.get("cone", "pyramidal"), BODIES)
            if kw.get("condim6"):
                m.geom_condim[[m.geom(f"{leg}_foot").id for leg in robot.LEGS]] = 6
                m.dof_frictionloss[6:18] = 0.05
            native = native_run(m, args.feature_steps)
            row = result["features"][name] = {"native contacts": int(native.ncon)}
            for impl in args.impls:
                print(f"[features {name} {impl}]", flush=True)
                try:
                    d = mjx_run(m, impl, args.feature_steps)
                    row[impl] = f"{np.abs(np.asarray(d.qpos) - native.qpos).max():.1e}"
                except Exception as err:  # noqa: BLE001
                    row[impl] = _error(err)
                print(f"  {row[impl]}", flush=True)
                save()
    if "sensors" in args.sections:
        names = list(SENSORS)
        mjcf = {n: SENSORS[n].replace('name="s"', f'name="s{i}"') for i, n in enumerate(names)}
        rows = {n: result["sensors"].setdefault(n, {}) for n in names}
        for impl in args.impls:
            taken = []
            for n in names:
                try:
                    backend.put_model(scene(sensor=mjcf[n]), impl)
                    taken.append(n)
                except Exception as err:  # noqa: BLE001
                    rows[n][impl] = "put_model: " + _error(err)
            # all the sensors put_model takes in one model; one at a time if that step fails
            groups = [taken]
            for group in groups:
                print(f"[sensors {impl}: {len(group)} in one model]", flush=True)
                m = scene(sensor="".join(mjcf[n] for n in group))
                native = native_run(m, 10)
                try:
                    d = mjx_run(m, impl, 10)
                except Exception as err:  # noqa: BLE001
                    if len(group) > 1:
                        groups += [[n] for n in group]
                    else:
                        rows[group[0]][impl] = "step: " + _error(err)
                    continue
                for n in group:
                    i = m.sensor(f"s{names.index(n)}").id
                    a, dim = m.sensor_adr[i], m.sensor_dim[i]
                    diff = np.abs(np.asarray(d.sensordata)[a:a + dim] - native.sensordata[a:a + dim]).max()
                    rows[n][impl] = f"ok, {diff:.1e}"
                save()
    save()
    print(markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
