"""Each MLflow run says what it read: the raw data, the project's commit, and which earlier run
wrote every file it read instead of producing it.

- Raw data (the dataset of type ``RecordingsDataset``, e.g. ``raw_recordings``): the parameter
  ``raw_dir`` and the tags ``ped_pipeline.raw.path`` (absolute), ``ped_pipeline.raw.files`` (the
  recordings read) and ``ped_pipeline.raw.sha256`` (of their keys and contents, as read).
- The project: ``mlflow.source.git.commit`` and ``ped_pipeline.git_dirty`` when the project is a git
  checkout.
- Lineage: every file a run saves is recorded by content, tag ``ped_pipeline.output.<dataset>`` =
  its SHA-256. A run that loads a file no node of it writes (``--pipelines=embed`` reads
  ``encoder_model``) looks the hash up in the store: tag ``ped_pipeline.lineage.<dataset>`` = the
  producing run's id, and a link to that run in the description. A file no recorded run wrote (copied
  in, or changed since) is tagged ``unknown``, a producer that did not finish is named with its
  status; both with a warning.
"""

from __future__ import annotations

import hashlib
import logging
import subprocess
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import mlflow
from kedro.framework.hooks import hook_impl
from mlflow.tracking import MlflowClient

from ped_pipeline.datasets.recordings import RecordingsDataset
from ped_pipeline.hashing import file_sha256

from .mlflow_runs import append_note, search_all_runs

logger = logging.getLogger(__name__)

OUTPUT_TAG = "ped_pipeline.output."
LINEAGE_TAG = "ped_pipeline.lineage."
RAW_TAG = "ped_pipeline.raw."


def recordings_sha256(recordings: Mapping[str, Callable[[], str] | str]) -> str:
    """SHA-256 of loaded recordings: each key and its text, in key order."""
    digest = hashlib.sha256()
    for key in sorted(recordings):
        text = recordings[key]
        digest.update(key.encode() + b"\0")
        digest.update((text() if callable(text) else text).encode() + b"\0")
    return digest.hexdigest()


def local_path(dataset: Any) -> Path | None:
    """The local file or folder a file dataset reads and writes, else ``None``."""
    if getattr(dataset, "_protocol", "file") not in ("file", None):
        return None
    try:
        path = dataset._get_load_path() if hasattr(dataset, "_get_load_path") else None
    except Exception:  # a versioned dataset without a version yet
        path = None
    path = path or getattr(dataset, "_filepath", None)
    return Path(str(path)) if path else None


def git_commit(project: Path) -> tuple[str, bool] | None:
    """``(commit, dirty)`` of the checkout holding ``project``, ``None`` when it is not one."""

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(project), *args], capture_output=True, text=True, check=True
        ).stdout.strip()

    try:
        return git("rev-parse", "HEAD"), bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.CalledProcessError):
        return None


def run_link(run) -> str:
    """A Markdown link to a run in the MLflow UI (relative: it opens from the run's page)."""
    return f"[{run.info.run_name}](#/experiments/{run.info.experiment_id}/runs/{run.info.run_id})"


class ProvenanceHook:
    """Raw data, commit and lineage of every MLflow run."""

    def __init__(self) -> None:
        self._run_id: str | None = None
        self._catalog = None
        self._inputs: set[str] = set()
        self._traced: set[str] = set()

    @hook_impl
    def before_pipeline_run(self, run_params: dict[str, Any], pipeline, catalog) -> None:
        run = mlflow.active_run()
        self._run_id = run.info.run_id if run else None
        if self._run_id is None:
            return
        self._catalog = catalog
        self._inputs = set(pipeline.inputs())
        self._traced = set()
        checkout = git_commit(Path(run_params["project_path"]))
        if checkout:
            commit, dirty = checkout
            mlflow.set_tags({"mlflow.source.git.commit": commit, "ped_pipeline.git_dirty": dirty})

    @hook_impl
    def after_dataset_loaded(self, dataset_name: str, data: Any, node) -> None:
        if self._run_id is None or dataset_name in self._traced:
            return
        dataset = self._catalog.get(dataset_name)
        if isinstance(dataset, RecordingsDataset):
            self._traced.add(dataset_name)
            self._log_raw(dataset, data)
        elif dataset_name in self._inputs:
            path = local_path(dataset)
            if path is not None and path.exists():
                self._traced.add(dataset_name)
                self._log_lineage(dataset_name, path)

    @hook_impl
    def after_dataset_saved(self, dataset_name: str, data: Any, node) -> None:
        if self._run_id is None:
            return
        dataset = self._catalog.get(dataset_name)
        path = local_path(dataset)
        if path is None or not path.exists() or isinstance(dataset, RecordingsDataset):
            return
        MlflowClient().set_tag(self._run_id, OUTPUT_TAG + dataset_name, file_sha256(path))

    def _log_raw(self, dataset: RecordingsDataset, recordings: Mapping[str, Any]) -> None:
        raw_dir = dataset._describe()["path"]
        client = MlflowClient()
        if "raw_dir" not in client.get_run(self._run_id).data.params:  # a node may log it too
            client.log_param(self._run_id, "raw_dir", raw_dir)
        client.set_tag(self._run_id, RAW_TAG + "path", str(Path(raw_dir).resolve()))
        client.set_tag(self._run_id, RAW_TAG + "files", str(len(recordings)))
        client.set_tag(self._run_id, RAW_TAG + "sha256", recordings_sha256(recordings))

    def _log_lineage(self, dataset_name: str, path: Path) -> None:
        client = MlflowClient()
        sha = file_sha256(path)
        producers = search_all_runs(
            client,
            f"tags.`{OUTPUT_TAG}{dataset_name}` = '{sha}'",
            order_by=["attributes.start_time DESC"],
            max_results=1,
        )
        if not producers:
            client.set_tag(self._run_id, LINEAGE_TAG + dataset_name, "unknown")
            append_note(
                client, self._run_id, f"`{dataset_name}` ({path}): no recorded run wrote it."
            )
            logger.warning(
                "%s (%s) was not written by any run of this MLflow store (copied in, or changed"
                " since it was written)",
                dataset_name,
                path,
            )
            return
        producer = producers[0]
        status = producer.info.status
        client.set_tag(self._run_id, LINEAGE_TAG + dataset_name, producer.info.run_id)
        ended = "" if status == "FINISHED" else f" ({status})"
        append_note(client, self._run_id, f"`{dataset_name}` from run {run_link(producer)}{ended}.")
        if status != "FINISHED":
            logger.warning(
                "%s (%s) was written by run %s, which ended %s: it may not match the files fitted"
                " with it",
                dataset_name,
                path,
                producer.info.run_id,
                status,
            )
