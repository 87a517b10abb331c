"""A bad parameter value stops the run with one line naming the key and where it was set, before
any MLflow run opens (the section classes of ``ped_pipeline.schema``)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hook_runs import copy_project, kedro_in, runs, store_uri
from mlflow.tracking import MlflowClient

pytestmark = pytest.mark.integration  # a real kedro run in a project copy


def test_a_bad_value_is_refused_before_any_run_with_one_line(tmp_path: Path):
    path, uri = copy_project(tmp_path / "project"), store_uri(tmp_path / "store")
    result = kedro_in(
        path, uri, "run", "--pipelines=data_processing", "--params=reachability.v0=smoothed"
    )
    assert result.returncode == 1
    line = result.stderr.strip().splitlines()[-1]
    assert line == (
        "Error: reachability.v0 must be one of ('measured', 'causal'), got 'smoothed' (in --params)"
    )
    assert "Traceback" not in result.stdout + result.stderr
    assert runs(MlflowClient(uri)) == []
