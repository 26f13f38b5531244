"""Run `python -m MODULE ARGS` with the render-only packages (PyOpenGL, glfw, mediapy) blocked,
as on a GPU node that installs experiments/device/slim_wheels.sh's set, which lacks them.

    PYTHONPATH=<the slim set installed> python experiments/device/without_render.py a1_brax.batch --tasks forward ...
"""

import importlib.abc
import runpy
import sys

BLOCKED = ("OpenGL", "glfw", "mediapy")


class BlockRender(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r} (not in the training wheels: experiments/device/slim_wheels.sh)", name=name)
        return None


if __name__ == "__main__":
    sys.meta_path.insert(0, BlockRender())
    module, sys.argv = sys.argv[1], sys.argv[1:]
    import mujoco.mjx  # noqa: E402  (after the blocker: where the run's packages come from)
    print(f"mujoco: {mujoco.__file__}\nmujoco.mjx: {mujoco.mjx.__file__}", flush=True)
    runpy.run_module(module, run_name="__main__", alter_sys=True)
