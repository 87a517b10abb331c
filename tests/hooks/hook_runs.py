"""Helpers of the hooks tests: real ``kedro run`` processes in project copies, each against an
MLflow store of its own."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from conftest import (
    KEDRO_SERVER,
    SMALL_DEMO,
    TINY_TRAIN,
    copy_project,
    kedro_env,
    kedro_in,
    store_uri,
)
from forked_kedro import ForkedRun
from mlflow.tracking import MlflowClient

POLL_S = 0.5
WAIT_S = 300  # a guard against a hung run, not a speed requirement


def start_kedro(project: Path, uri: str, *args: str) -> ForkedRun:
    """``kedro <args>`` in ``project`` as a real process (forked from the kedro server), output to
    ``project/<n>.out``."""
    out = project / f"{len(list(project.glob('*.out')))}.out"
    return KEDRO_SERVER.start(args, project, kedro_env(uri), out, out)


def wait_for(condition: Callable[[], object], what: str) -> object:
    """Polls ``condition`` until it is truthy (at most :data:`WAIT_S`)."""
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(POLL_S)
    raise AssertionError(f"timed out waiting for {what}")


def runs(client: MlflowClient, filter_string: str = "") -> list:
    """Every run of the store, oldest first."""
    experiments = [e.experiment_id for e in client.search_experiments()]
    if not experiments:
        return []
    return client.search_runs(
        experiments, filter_string, order_by=["attributes.start_time ASC"], max_results=1000
    )


__all__ = [
    "SMALL_DEMO",
    "TINY_TRAIN",
    "copy_project",
    "kedro_env",
    "kedro_in",
    "runs",
    "start_kedro",
    "store_uri",
    "wait_for",
]
