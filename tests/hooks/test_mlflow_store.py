"""The MLflow store survives first-time runs started together; a damaged store is refused in one
line that says how to recover, and following that line recovers it."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
from hook_runs import SMALL_DEMO, copy_project, kedro_in, runs, start_kedro, store_uri
from mlflow.tracking import MlflowClient

from ped_pipeline.hooks.mlflow_store import leftover_migration_tables, sqlite_path


def test_sqlite_paths_are_relative_to_the_project():
    project = Path("/p")
    assert sqlite_path("sqlite:///mlflow.db", project) == Path("/p/mlflow.db")
    assert sqlite_path("sqlite:////abs/store.db", project) == Path("/abs/store.db")
    assert sqlite_path("http://127.0.0.1:5000", project) is None


@pytest.mark.integration
def test_two_first_runs_at_once_share_one_fresh_store(tmp_path: Path):
    # Two project copies (their data apart), one store that does not exist yet.
    uri = store_uri(tmp_path / "store")
    projects = [copy_project(tmp_path / name) for name in ("a", "b")]
    processes = [
        start_kedro(p, uri, "run", "--pipelines=demo_data", f"--params={SMALL_DEMO}")
        for p in projects
    ]
    codes = [process.wait() for process in processes]
    outputs = [next(p.glob("*.out")).read_text() for p in projects]
    assert codes == [0, 0], outputs
    client = MlflowClient(uri)
    assert sorted(e.name for e in client.search_experiments()) == ["Default", "ped_pipeline_demo"]
    assert [run.info.status for run in runs(client)] == ["FINISHED", "FINISHED"]
    assert leftover_migration_tables(tmp_path / "store" / "mlflow.db") == []


@pytest.mark.integration
def test_a_half_migrated_store_is_refused_in_one_line_and_the_line_recovers_it(tmp_path: Path):
    project = copy_project(tmp_path / "project")
    db = tmp_path / "store" / "mlflow.db"
    uri = store_uri(db.parent)
    MlflowClient(uri).search_experiments()  # creates the store
    with sqlite3.connect(db) as connection:  # what a migration interrupted in batch mode leaves
        connection.execute("CREATE TABLE _alembic_tmp_tags (key VARCHAR(250), value TEXT)")
    args = ("run", "--pipelines=demo_data", f"--params={SMALL_DEMO}")

    refused = kedro_in(project, uri, *args)
    assert refused.returncode == 1
    line = refused.stderr.strip().splitlines()[-1]
    assert line.startswith(f"Error: MLflow store {db} is damaged")
    assert f"sqlite3 {db} 'DROP TABLE _alembic_tmp_tags'" in line
    assert "Traceback" not in refused.stdout + refused.stderr

    with sqlite3.connect(db) as connection:  # the repair the line gives (the upgrade: a no-op here)
        connection.execute("DROP TABLE _alembic_tmp_tags")
    recovered = kedro_in(project, uri, *args)
    assert recovered.returncode == 0, recovered.stderr[-2000:]
    assert [run.info.status for run in runs(MlflowClient(uri))] == ["FINISHED"]
