# Here: the wheels a training call needs, smaller, into .whl-train/ (ignored, 11.4 MiB), for calls whose
# tree and carry press on a 64 MiB limit on what a call may send. From .whl/
# (the full set, docs/GPU.md, 21 MiB) it
#   - leaves out the wheels that only rendering uses (PyOpenGL, glfw, mediapy: training, the
#     batch and MJX evals import none of them; checked with them blocked),
#   - rewrites mujoco-mjx's wheel without mujoco/mjx/test_data/ (the models of MJX's own tests
#     and speed test: 15.6 MiB unpacked, 6.2 of the wheel's 6.9 MiB; nothing else reads them),
#     and mujoco-core's without mujoco/doc/ (MuJoCo's documentation, .rst and images: 0.75 of its
#     9.3 MiB; no code reads it), each RECORD to match; every other file is copied byte for byte.
# Calls then carry ".whl-train" and set WHEELS=.whl-train for experiments/device/setup.sh.
# Usage: bash experiments/device/slim_wheels.sh
set -euo pipefail
src=.whl dest=.whl-train
ls "$src"/mujoco_mjx-*.whl > /dev/null || { echo "no $src/mujoco_mjx-*.whl: fill it with pip download first (docs/GPU.md)"; exit 1; }
rm -rf "$dest" && mkdir -p "$dest"
drop_from() {  # wheel folder: copy the wheel into $dest without the files under folder
  python3 - "$1" "$dest/$(basename "$1")" "$2" <<'PY'
import sys, zipfile
source, target, drop = sys.argv[1:]
with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as new:
    for item in old.infolist():
        if item.filename.startswith(drop):
            continue
        data = old.read(item)
        if item.filename.endswith(".dist-info/RECORD"):
            data = b"".join(line for line in data.splitlines(keepends=True) if not line.startswith(drop.encode()))
        new.writestr(item, data)
PY
}
for wheel in "$src"/*.whl; do
  case $(basename "$wheel") in
    pyopengl-*|PyOpenGL-*|glfw-*|mediapy-*) ;;
    mujoco_mjx-*) drop_from "$wheel" mujoco/mjx/test_data/ ;;
    mujoco_core-*) drop_from "$wheel" mujoco/doc/ ;;
    *) cp "$wheel" "$dest/" ;;
  esac
done
du -sh "$src" "$dest"
