# Sourced at the start of every command on an offline GPU node (docs/GPU.md):
# installs the carried wheels (.whl/, filled with `pip download`, or WHEELS=.whl-train,
# the training-only set of experiments/device/slim_wheels.sh) and sets the paths.
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
  --target /tmp/site "${WHEELS:-.whl}"/*.whl || return 1
export PYTHONPATH=/tmp/site:$PWD
export PYTHONUNBUFFERED=1
export XLA_FLAGS="${XLA_FLAGS:-} --xla_gpu_triton_gemm_any=true"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
