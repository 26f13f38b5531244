#!/usr/bin/env bash
# The package as a user gets it: build the wheel, install it into a fresh virtual environment
# outside the checkout (the tested versions of constraints.txt), and from another directory run
# the console scripts on the data the wheel carries: the version, an evaluation of the shipped
# forward policy, and a one-update training run. Usage: bash .ci/wheel_check.sh (make wheel-check).
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
python=${PYTHON:-python3}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
started=$SECONDS
version=$(sed -n 's/^__version__ = "\([^"]*\)".*/\1/p' "$repo/a1_brax/__init__.py")
test -n "$version" || { echo "wheel check: no __version__ in a1_brax/__init__.py" >&2; exit 1; }

# Build from a copy of what the wheel is made of (tracked and new files, symlinks followed), so
# that no stale build/ output gets in and the checkout is left as it was.
mkdir "$work/src" "$work/dist" "$work/elsewhere"
if git -C "$repo" rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  (cd "$repo" && git ls-files -z --cached --others --exclude-standard -- \
      pyproject.toml README.md LICENSE NOTICE a1_brax configs assets policies \
    | tar --null -T - --ignore-failed-read --dereference -cf -) | tar -xf - -C "$work/src"
else
  cp -rL "$repo/pyproject.toml" "$repo/README.md" "$repo/LICENSE" "$repo/NOTICE" \
    "$repo/a1_brax" "$repo/configs" "$repo/assets" "$repo/policies" "$work/src"
fi
"$python" -m venv "$work/venv"
pip=("$work/venv/bin/python" -m pip -q)
"${pip[@]}" wheel --no-deps "$work/src" -w "$work/dist"
wheel=$(ls "$work"/dist/a1_brax-"$version"-*.whl)
"${pip[@]}" install --no-compile -c "$repo/constraints.txt" "$wheel"  # bytecode as imported
echo "wheel check: built and installed $(basename "$wheel") in $((SECONDS - started)) s"

cd "$work/elsewhere"
export PATH="$work/venv/bin:$PATH"
test "$(a1-eval --version)" = "a1_brax $version"
python - "$work/venv" <<'EOF'
import pathlib, sys
import a1_brax
from a1_brax import resources
venv = pathlib.Path(sys.argv[1]).resolve()
for found in (pathlib.Path(a1_brax.__file__), resources.config_dir(), resources.asset_dir("a1"), resources.policy_dir()):
    assert venv in found.resolve().parents, f"{found} is not the installed package's"
shipped = [resources.shipped_policy(task) for task in a1_brax.available_tasks()]
shipped.append(resources.policy_dir() / "forward.metrics.jsonl.gz")  # demo's learning curves (a link in the tree)
assert all(path.is_file() for path in shipped), [path for path in shipped if not path.is_file()]
EOF

step=$SECONDS
a1-eval --task forward --episodes 2
python - <<'EOF'
import json
result = json.load(open("eval/forward.json"))
assert result["task"] == "forward" and result["rows"][0]["episodes"] == 2, result
EOF
echo "wheel check: a1-eval in $((SECONDS - step)) s"

# One update is mostly compiling: XLA's quicker settings of the tests (tests/testenv.py).
step=$SECONDS
XLA_FLAGS="--xla_backend_optimization_level=0 --xla_cpu_use_fusion_emitters=false" a1-train --task forward --profile cpu --run-dir run --set train.num_updates=1 \
  --set train.updates_per_call=1 --set train.checkpoint_every=1
python - <<'EOF'
import json
metrics = [json.loads(line) for line in open("run/metrics.jsonl")]
host = json.loads(open("run/hosts.jsonl").readline())
assert metrics and open("run/policy.msgpack", "rb").read(1), "no metrics or policy"
assert "commit" not in host["a1_brax"], host["a1_brax"]  # an installed wheel is no checkout
print(f"wheel check: {len(metrics)} update(s) logged; hosts.jsonl: a1_brax {host['a1_brax']}")
EOF
echo "wheel check: a1-train in $((SECONDS - step)) s"
echo "wheel check: passed in $((SECONDS - started)) s"
