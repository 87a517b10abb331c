"""A run that fails on the user's input ends with one line; the traceback is in the log file."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import SIND
from hook_runs import copy_project, kedro_in, runs, store_uri
from kedro.io import DatasetError
from mlflow.tracking import MlflowClient

from ped_pipeline.errors import UserError
from ped_pipeline.hooks.user_errors import UserErrorHook, exception_chain


@pytest.fixture
def project(tmp_path: Path) -> tuple[Path, str]:
    return copy_project(tmp_path / "project"), store_uri(tmp_path / "store")


def test_a_user_error_is_found_below_the_wrappers_of_kedro():
    hook = UserErrorHook()
    try:
        try:
            raise UserError("tracks.csv row 3: frame_id 9.5 is not a whole number")
        except UserError as inner:
            raise RuntimeError("Failed while loading data from dataset") from inner
    except RuntimeError as outer:
        error = outer
    assert [type(e) for e in exception_chain(error)] == [RuntimeError, UserError]
    assert hook.user_error(error).message.startswith("tracks.csv row 3")
    assert hook.user_error(ValueError("a bug")) is None


def failed_load(cause: Exception) -> DatasetError:
    try:
        try:
            raise cause
        except Exception as inner:
            raise DatasetError("Failed while loading data from dataset") from inner
    except DatasetError as outer:
        return outer


def test_an_unreadable_input_is_the_users_a_dataset_bug_is_not():
    hook = UserErrorHook()
    hook._inputs, hook._loading = {"encoder_model"}, "encoder_model"
    missing = hook.user_error(failed_load(FileNotFoundError("encoder_model.pt")))
    assert missing.message.startswith("cannot load encoder_model, an input of this run: ")
    assert hook.user_error(failed_load(TypeError("a bug in a dataset class"))) is None
    hook._loading = "chunks"  # written by this run: its failure is not an input's
    assert hook.user_error(failed_load(FileNotFoundError("chunks.parquet"))) is None


@pytest.mark.integration
def test_a_bad_parameter_ends_with_one_line_and_the_traceback_in_the_log_file(project):
    path, uri = project
    result = kedro_in(
        path,
        uri,
        "run",
        "--pipelines=data_processing",
        # found only while the run reads the files (a bad key or value is refused before any
        # run: tests/hooks/test_parameter_values.py)
        f"--params=raw_dir={SIND},frame_rate=5",
    )
    assert result.returncode == 1
    output = result.stdout + result.stderr
    assert "Traceback" not in output
    line = result.stderr.strip().splitlines()[-1]
    assert line.startswith("Error: ") and "frame_rate=5 but its frame ids and timestamps" in line
    log = (path / "info.log").read_text()
    assert "Traceback (most recent call last)" in log
    [run] = runs(MlflowClient(uri))
    assert run.info.status == "FAILED"  # kedro-mlflow still closed the run
