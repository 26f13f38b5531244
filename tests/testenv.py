"""The test suite's process settings, applied before anything imports JAX or MuJoCo: the CPU,
headless rendering, quick XLA compile flags and one persistent compilation cache. Imported by
tests/conftest.py and experiments/tests/conftest.py."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco: headless rendering
# The tests' programs are tiny and compiled once each, so compiling is most of the suite's time:
# LLVM's optimisations off (XLA's backend level 0) and XLA's older CPU fusion emitters compile
# the first trainer test in 40 s instead of 61 (docs/DESIGN.md, "Tests"). Subprocesses (the
# parallel worker, the notebook) inherit the flags.
_TEST_XLA_FLAGS = "--xla_backend_optimization_level=0 --xla_cpu_use_fusion_emitters=false"
if "--xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _TEST_XLA_FLAGS).strip()

import jax  # noqa: E402

# One persistent compilation cache for the whole session: tests that build equal computations
# (the same config through the CLI and through a fixture, say) compile them once.
_CACHE_DIR = os.environ.setdefault("A1_BRAX_TEST_JAX_CACHE", os.path.join(
    os.environ.get("TMPDIR", "/tmp"), f"a1_brax_jax_cache_{os.getuid()}"))
jax.config.update("jax_compilation_cache_dir", _CACHE_DIR)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
# The same cache for the tests' subprocesses (the CLIs, the parallel worker, the notebook's
# kernel): JAX reads these variables at import, so a resumed CLI run finds its first run's programs.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _CACHE_DIR)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")
