"""Real ``kedro run`` sessions in a project copy: the summary ends the run, the log is quiet, and
MLflow gets a descriptive name, every parameter, the pipeline tags and the model-training kind."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from ped_pipeline.hooks.mlflow_runs import EXPERIMENT_KIND_TAG, MODEL_TRAINING, PIPELINES_TAG
from ped_pipeline.hooks.summary import RULE

pytestmark = pytest.mark.integration  # real kedro runs

PROJECT_ROOT = Path(__file__).resolve().parents[2]
SMALL_DEMO = "demo.n_pedestrians=40,demo.n_recordings=2,demo.recording_duration_s=300"


def _kedro_init_entry_points(folder: Path) -> Path:
    """A distribution declaring pyproject.toml's ``kedro.init`` entry points, so a subprocess has
    them even where the installed metadata of the package predates them."""
    declared = tomllib.loads((PROJECT_ROOT / "pyproject.toml").read_text())["project"]
    entry_points = declared["entry-points"]["kedro.init"]
    info = folder / "ped_pipeline_kedro_init-0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: ped_pipeline_kedro_init\nVersion: 0\n"
    )
    lines = "".join(f"{name} = {target}\n" for name, target in entry_points.items())
    (info / "entry_points.txt").write_text(f"[kedro.init]\n{lines}")
    return folder


def _run(project: Path, env: dict, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "kedro", "run", *args],
        cwd=project,
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )


def test_runs_end_with_a_summary_log_quietly_and_record_comparable_mlflow_runs(
    project_copy, tmp_path
):
    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    paths = [str(_kedro_init_entry_points(tmp_path / "entry_points")), str(PROJECT_ROOT / "src")]
    env = {
        **os.environ,
        "MLFLOW_TRACKING_URI": store,
        "PYTHONPATH": os.pathsep.join([*paths, os.environ.get("PYTHONPATH", "")]),
    }

    done = _run(
        project_copy, env, "--pipelines=demo_data,data_processing", f"--params={SMALL_DEMO}"
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    lines = done.stdout.rstrip().splitlines()
    assert lines[-1] == RULE, lines[-20:]  # the summary ends the run
    start = max(i for i, line in enumerate(lines[:-1]) if line == RULE)
    summary = "\n".join(lines[start:])
    finished = re.compile(
        r"run finished: pipelines (demo_data, data_processing|data_processing, demo_data)"
    )
    assert finished.search(summary), lines[-20:]  # Kedro orders the pipelines of a run as it likes
    assert "0 rows quarantined" in summary and "mlflow ui --backend-store-uri " + store in summary

    log = (project_copy / "info.log").read_text()
    assert " - WARNING - " not in log  # no library warning on a normal run
    assert "Loading data from" not in log and "Saving data to" not in log  # at DEBUG
    assert "\x1b[" not in log and "\r" not in log  # plain text, no progress bar
    assert finished.search(log)
    assert done.stderr.count("\r") == 0

    # a run that fails while it runs (a missing input or a bad parameter value stops a run before
    # it opens: test_stages, test_parameter_values; a frame rate the files contradict is found
    # only when they are read)
    failed = _run(project_copy, env, "--pipelines=data_processing", "--params=frame_rate=5")
    assert failed.returncode != 0
    assert "run failed" in failed.stdout
    assert "frame_rate=5 but its frame ids and timestamps give" in failed.stdout

    client = MlflowClient(store)
    experiment = client.get_experiment_by_name("ped_pipeline_demo")
    assert experiment.tags[EXPERIMENT_KIND_TAG] == MODEL_TRAINING
    first, second = sorted(
        client.search_runs([experiment.experiment_id]), key=lambda r: r.info.start_time
    )
    env_name, pipelines_ran, *overrides = first.info.run_name.split(" · ")
    assert env_name == "local" and sorted(pipelines_ran.split("+")) == [
        "data_processing",
        "demo_data",
    ]
    assert overrides == SMALL_DEMO.split(",")
    assert second.info.run_name == "local · data_processing · frame_rate=5"
    assert sorted(first.data.tags[PIPELINES_TAG].split(",")) == ["data_processing", "demo_data"]
    assert second.data.tags[PIPELINES_TAG] == "data_processing" and second.info.status == "FAILED"
    # the complete parameter set in both: compare shows only what differs
    assert set(first.data.params) == set(second.data.params) and len(first.data.params) > 150
    differ = {k for k, v in first.data.params.items() if second.data.params[k] != v}
    assert differ == {
        "demo.n_pedestrians",
        "demo.n_recordings",
        "demo.recording_duration_s",
        "frame_rate",
    }
