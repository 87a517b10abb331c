"""The tune pipeline on the small demo (local Ray, 2 CPUs, a tiny encoder, 3 trials of 2 epochs):
nested FINISHED MLflow runs with the objective, a best-params file inside the space that
``kedro run --config`` accepts; and a search whose injected failing trials are recorded FAILED
while the search ends normally."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import mlflow
import pytest
import yaml
from conftest import TINY_TRAIN, copy_project, kedro_env, kedro_in, store_uri

from ped_pipeline.scale.search import TuneSettings, in_space, run_search, search_data

pytestmark = pytest.mark.integration  # kedro runs and a local Ray cluster

ROOT = Path(__file__).resolve().parents[2]
BASE = {
    section: yaml.safe_load((ROOT / f"conf/base/parameters_{section}.yml").read_text())[section]
    for section in ("train", "cluster", "reachability", "evaluation", "tune")
}
# A tiny encoder, 2 epochs, 3 trials on a local Ray of 2 CPUs.
SEARCH = f"{TINY_TRAIN},train.max_epochs=2,tune.num_samples=3,tune.ray.num_cpus=2"


def _kedro(project: Path, uri: str, *args: str) -> subprocess.CompletedProcess:
    result = kedro_in(project, uri, *args)
    assert result.returncode == 0, (
        f"kedro {args} failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    )
    return result


@pytest.fixture(scope="module")
def searched(demo_processed, tmp_path_factory):
    """``kedro run --pipelines=tune`` on a copy of the processed demo, with its own store."""
    folder = tmp_path_factory.mktemp("tune")
    project = copy_project(folder / "project")
    shutil.copytree(demo_processed.project_path / "data", project / "data", dirs_exist_ok=True)
    uri = store_uri(folder)
    _kedro(project, uri, "run", "--pipelines=tune", f"--params={SEARCH}")
    mlflow.set_tracking_uri(uri)
    runs = mlflow.search_runs(search_all_experiments=True, output_format="list")
    return project, uri, runs


def test_every_trial_is_a_finished_mlflow_run_nested_under_the_kedro_run(searched):
    _, _, runs = searched
    parents = [r for r in runs if "mlflow.parentRunId" not in r.data.tags]
    assert len(parents) == 1
    parent = parents[0]
    trials = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent.info.run_id]
    assert len(trials) == 3 and {t.info.status for t in trials} == {"FINISHED"}
    client = mlflow.MlflowClient()
    finals = []
    for trial in trials:
        history = client.get_metric_history(trial.info.run_id, "objective")
        assert 1 <= len(history) <= 2  # per epoch (ASHA may stop a trial after the first)
        # the objective is the best validation loss so far: it never rises
        values = [m.value for m in sorted(history, key=lambda m: m.step)]
        assert values == sorted(values, reverse=True)
        assert set(trial.data.params) == set(BASE["tune"]["space"])
        finals.append((values[-1], trial.data.params))
    best_value, best_params = min(finals, key=lambda f: f[0])
    assert parent.data.metrics["tune.best_objective"] == pytest.approx(best_value)
    assert parent.data.metrics["tune.trials_finished"] == 3
    assert parent.data.metrics["tune.trials_failed"] == 0
    assert {k: parent.data.params[f"best.{k}"] for k in best_params} == best_params


def test_the_best_params_lie_in_the_space_and_kedro_run_config_takes_them(searched):
    project, uri, _ = searched
    path = project / "data/08_reporting/tune_best_params.yml"
    params = yaml.safe_load(path.read_text())["run"]["params"]
    train = params["train"]
    values = {
        "train.learning_rate": train["learning_rate"],
        "train.model.dropout": train["model"]["dropout"],
        "train.masking.ratio": train["masking"]["ratio"],
    }
    assert set(values) == set(BASE["tune"]["space"])
    assert in_space(BASE["tune"]["space"], values)
    # the file is a run configuration: Kedro and the parameter-keys hook accept it ...
    _kedro(project, uri, "run", f"--config={path}", "--pipelines=data_processing")
    # ... and its values replace the configured ones, the rest of `train` kept
    loaded = subprocess.run(
        [
            sys.executable,
            "-c",
            "import json, sys, yaml\n"
            "from kedro.framework.session import KedroSession\n"
            "from kedro.framework.startup import bootstrap_project\n"
            "bootstrap_project('.')\n"
            "params = yaml.safe_load(open(sys.argv[1]))['run']['params']\n"
            "with KedroSession.create('.', runtime_params=params) as session:\n"
            "    print(json.dumps(session.load_context().params['train']))\n",
            str(path),
        ],
        cwd=project,
        env=kedro_env(uri),
        capture_output=True,
        text=True,
        check=True,
    )
    train_params = json.loads(loaded.stdout.strip().splitlines()[-1])
    assert train_params["learning_rate"] == values["train.learning_rate"]
    assert train_params["model"]["dropout"] == values["train.model.dropout"]
    assert train_params["model"]["d_model"] == BASE["train"]["model"]["d_model"]


def test_a_failing_trial_is_recorded_failed_and_the_search_ends_normally(demo_in_process, tmp_path):
    # n_heads = 3 does not divide d_model = 16: the encoder refuses it, so that trial raises
    uri = store_uri(tmp_path)
    mlflow.set_tracking_uri(uri)
    experiment = mlflow.create_experiment("failing")
    parent = mlflow.MlflowClient().create_run(experiment).info.run_id
    train = {
        **BASE["train"],
        "max_epochs": 1,
        "batch_size": 256,
        "progress": False,
        "model": {**BASE["train"]["model"], "d_model": 16, "d_ff": 32, "n_layers": 1},
    }
    settings = TuneSettings.from_params(
        {
            **BASE["tune"],
            "space": {"train.model.n_heads": {"choice": [2, 3]}},
            "num_samples": 3,
            "ray": {"num_cpus": 2},
        }
    )
    base = {**{k: BASE[k] for k in ("cluster", "reachability", "evaluation")}, "train": train}
    data = search_data(
        demo_in_process.chunks, demo_in_process.track_split, None, train, settings.objective
    )
    outcome = run_search(
        settings,
        base,
        data,
        tracking_uri=uri,
        experiment_name="failing",
        parent_run_id=parent,
    )
    trials = outcome.trials
    heads = trials["train.model.n_heads"]
    assert len(trials) == 3 and set(heads) == {2, 3}  # the seeded search draws both
    assert (trials.loc[heads == 3, "status"] == "ERROR").all()
    assert trials.loc[heads == 3, "error"].str.contains("divisible by n_heads").all()
    assert (trials.loc[heads == 2, "status"] == "TERMINATED").all()
    assert outcome.best == {"train.model.n_heads": 2} and math.isfinite(outcome.best_objective)
    children = mlflow.search_runs(
        [experiment], filter_string=f"tags.mlflow.parentRunId = '{parent}'", output_format="list"
    )
    statuses = sorted((int(r.data.params["train.model.n_heads"]), r.info.status) for r in children)
    assert statuses == sorted((int(h), "FAILED" if h == 3 else "FINISHED") for h in heads)


def test_without_ray_the_tune_run_stops_with_one_line_naming_the_extra(searched, tmp_path):
    project, uri, _ = searched
    # a `ray` that cannot be imported, ahead of the installed one (as if the extra were missing)
    (tmp_path / "ray").mkdir()
    (tmp_path / "ray" / "__init__.py").write_text(
        "raise ImportError(\"No module named 'ray'\", name='ray')\n"
    )
    env = kedro_env(uri)
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), env.get("PYTHONPATH", "")])
    result = subprocess.run(
        [sys.executable, "-m", "kedro", "run", "--pipelines=tune", f"--params={SEARCH}"],
        cwd=project,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode != 0
    errors = [line for line in result.stderr.splitlines() if line.startswith("Error:")]
    assert errors == [
        "Error: --pipelines=tune needs Ray (ray is not installed): install the ray extra, "
        'pip install -e ".[ray]"'
    ]
    assert "Traceback" not in result.stderr
