"""experiments/explore.ipynb: committed without outputs, and runs top to bottom headless.

The execution test runs the notebook as committed (its small defaults) in a fresh python3 kernel
of this interpreter, with nbclient, and fails on the first cell that raises. The executed copy is
written to the test's temp dir; the committed notebook is never touched. About 2.5 minutes on a
2-core CPU, nearly all of it compilation.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "explore.ipynb"
CELL_TIMEOUT_S = 900  # generous: one cell compiles a rollout (~20-60 s on a 2-core CPU)


def _code_cells(nb: dict) -> list[tuple[int, dict]]:
    return [(i, c) for i, c in enumerate(nb["cells"]) if c["cell_type"] == "code"]


def test_notebook_is_committed_without_outputs():
    nb = json.loads(NOTEBOOK.read_text())
    assert _code_cells(nb), "the notebook has no code cells"
    dirty = [f"cell {i}: {len(c.get('outputs', []))} outputs, execution_count {c.get('execution_count')}"
             for i, c in _code_cells(nb) if c.get("outputs") or c.get("execution_count") is not None]
    assert not dirty, (f"{NOTEBOOK.name} must be committed with outputs stripped "
                       f"(Kernel > Restart & Clear Output, or `jupyter nbconvert --clear-output --inplace`): "
                       + "; ".join(dirty))


@pytest.mark.slow
def test_notebook_runs_headless(tmp_path, monkeypatch):
    import nbclient
    import nbformat

    # A python3 kernel spec of exactly this interpreter (the venv), ahead of any user-level one.
    spec_dir = tmp_path / "jupyter" / "kernels" / "python3"
    spec_dir.mkdir(parents=True)
    (spec_dir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (test)", "language": "python"}))
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")

    committed = NOTEBOOK.read_bytes()
    nb = nbformat.reads(committed.decode(), as_version=4)
    client = nbclient.NotebookClient(
        nb, kernel_name="python3", timeout=CELL_TIMEOUT_S, allow_errors=False,
        resources={"metadata": {"path": str(NOTEBOOK.parent)}},  # the kernel's cwd, as in Jupyter
    )
    try:
        client.execute()
    finally:
        nbformat.write(nb, tmp_path / "explore.executed.ipynb")  # for inspection; never the original
    assert NOTEBOOK.read_bytes() == committed, "executing the notebook modified the committed file"
    errors = [o for _, c in _code_cells(nb) for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors, errors
    images = sum("image/png" in o.get("data", {}) for _, c in _code_cells(nb) for o in c.get("outputs", []))
    assert images >= 5, f"expected the notebook's plots, got {images} images"
