"""A bad parameter value stops the run with one line naming the key and where it was set, before
any MLflow run opens (the section classes of ``ped_pipeline.schema``)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hook_runs import copy_project, kedro_in, runs, store_uri
from mlflow.tracking import MlflowClient

pytestmark = pytest.mark.integration  # a real kedro run in a project copy


@pytest.mark.parametrize(
    ("params", "message"),
    [
        (
            "reachability.v0=smoothed",
            "reachability.v0 must be one of ('measured', 'causal'), got 'smoothed' (in --params)",
        ),
        (  # two keys that contradict each other, one of them a stage's own (data_processing)
            "chunking.min_chunk_length=100",
            "chunking.min_chunk_length=100 is above chunking.chunk_length=50: every chunk would "
            "be dropped; set min_chunk_length ≤ chunk_length (in --params)",
        ),
    ],
)
def test_a_bad_value_is_refused_before_any_run_with_one_line(
    tmp_path: Path, params: str, message: str
):
    path, uri = copy_project(tmp_path / "project"), store_uri(tmp_path / "store")
    result = kedro_in(path, uri, "run", "--pipelines=data_processing", f"--params={params}")
    assert result.returncode == 1
    line = result.stderr.strip().splitlines()[-1]
    assert line == f"Error: {message}"
    assert "Traceback" not in result.stdout + result.stderr
    assert runs(MlflowClient(uri)) == []
