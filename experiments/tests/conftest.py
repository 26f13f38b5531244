"""The experiment scripts' tests run with the test suite's process settings (tests/testenv.py)."""

import importlib.util
from pathlib import Path

_SPEC = importlib.util.spec_from_file_location(
    "a1_brax_testenv", Path(__file__).resolve().parents[2] / "tests" / "testenv.py")
_SPEC.loader.exec_module(importlib.util.module_from_spec(_SPEC))
