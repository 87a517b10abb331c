"""The notebooks run on a finished run's outputs: a small default run in a project copy
(``small_demo_run``), then each notebook executed top to bottom in a real kernel (nbclient)."""

from __future__ import annotations

import base64
import shutil
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

# a kedro run (small_demo_run, conftest.py, shared by the tests of its group), then the notebook
# in a kernel
pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("small_demo_run")]

PROJECT_ROOT = Path(__file__).resolve().parents[2]


def test_reachable_sets_notebook_draws_an_instance_of_a_finished_run(small_demo_run):
    notebooks = small_demo_run.project / "notebooks"
    shutil.copytree(PROJECT_ROOT / "notebooks", notebooks)
    notebook = nbformat.read(notebooks / "reachable_sets.ipynb", as_version=4)

    NotebookClient(
        notebook, timeout=600, kernel_name="python3", resources={"metadata": {"path": notebooks}}
    ).execute()

    outputs = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    images = [o["data"]["image/png"] for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 1 and base64.b64decode(images[0])[:8] == b"\x89PNG\r\n\x1a\n"
    table = next(o["data"]["text/plain"] for o in outputs if "final_area" in str(o.get("data")))
    assert "baseline" in table and "physics" in table
