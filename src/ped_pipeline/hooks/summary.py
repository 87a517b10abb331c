"""The last lines of every ``kedro run``: what ran, where it was logged, what it found, where the
results are and how to open them; a failed run ends with its one-line reason.

The numbers are read from the run's own outputs as they are saved (``after_dataset_saved``), so
the summary costs no extra loading and reports only what this run produced. The lines go to the
``ped_pipeline.summary`` logger (``conf/logging.yml`` prints it as plain text and keeps it in the
log file).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mlflow
from kedro.framework.hooks import hook_impl

from ped_pipeline.errors import UserError
from ped_pipeline.selection.settings import method_label

from .mlflow_runs import environment, pipeline_names

logger = logging.getLogger("ped_pipeline.summary")

# Outputs whose contents the summary reads; every saved file ending in these is listed by path.
HEADLINE_DATASETS = (
    "data_processing_report",
    "training_history",
    "learning_check_report",
    "cluster_report",
    "reachability_summary",
    "evaluation_summary",
)
TABLE_I_DATASETS = ("table_i_markdown", "table_i")
FIGURE_SUFFIXES = (".png",)
RULE = "─" * 72
# MLflow 3.18's UI picks its GenAI or "Model training" view from this URL parameter (else from the
# browser's last choice, GenAI by default), not from the experiment's kind tag.
MODEL_TRAINING_VIEW = "workflowType=machine_learning"
REPORT_DATASETS = ("evaluation_summary", "reachability_summary_markdown", "data_processing_report")


@dataclass
class RunRecord:
    """What a run did, gathered by :class:`RunSummaryHook`."""

    env: str = ""
    pipelines: list[str] = field(default_factory=list)
    project_path: Path | None = None
    run_id: str | None = None
    run_name: str | None = None
    experiment_id: str | None = None
    tracking_uri: str | None = None
    saved: dict[str, Any] = field(default_factory=dict)  # HEADLINE_DATASETS → data
    files: dict[str, str] = field(default_factory=dict)  # dataset → file written
    failed_node: str | None = None


def _share(value: Any) -> str:
    return (
        "–"
        if value is None or (isinstance(value, float) and math.isnan(value))
        else f"{100 * value:.1f} %"
    )


def _area(value: Any) -> str:
    return (
        "–"
        if value is None or (isinstance(value, float) and math.isnan(value))
        else f"{value:.1f} m²"
    )


def _headline_inclusion(method: Mapping[str, Any]) -> tuple[str, Any]:
    """("4.8s", value) for the longest horizon reported (``inclusion_<t>s`` keys)."""
    keys = [k for k in method if k.startswith("inclusion_") and k.endswith("s")]
    if not keys:
        return "", None
    key = max(keys, key=lambda k: float(k[len("inclusion_") : -1]))
    return key[len("inclusion_") :], method[key]


def data_lines(report: Mapping[str, Any]) -> list[str]:
    ingest, quarantine = report.get("ingest", {}), report.get("quarantine", {})
    chunking, dropped = report.get("chunking", {}), report.get("dropped_tracks", {})
    split = report.get("split", {}).get("tracks", {})
    return [
        f"data: {ingest.get('rows_in', 0)} rows from {len(ingest.get('recordings', []))} "
        f"recordings; {quarantine.get('entries', 0)} rows quarantined"
        + (
            f" ({', '.join(f'{k}: {v}' for k, v in quarantine['by_reason'].items())})"
            if quarantine.get("by_reason")
            else ""
        )
        + f"; {len(dropped)} tracks dropped (listed in data_processing_report.json); "
        f"{chunking.get('chunks', 0)} chunks of {chunking.get('tracks', 0)} tracks"
        + (
            f" (train/validation/test tracks {split.get('train', 0)}/{split.get('validation', 0)}/{split.get('test', 0)})"
            if split
            else ""
        )
    ]


def encoder_lines(history: Mapping[str, Any] | None, check: Mapping[str, Any] | None) -> list[str]:
    lines = []
    if history:
        lines.append(
            f"encoder: {len(history.get('epochs', []))} epochs, best validation loss "
            f"{history.get('best_validation_loss', math.nan):.4g} at epoch {history.get('best_epoch')} (from 0)"
        )
    if check:
        verdict = "beats" if check.get("model_beats_interpolation") else "does NOT beat"
        lines.append(
            f"encoder learning check (masked-value MSE): model {check['model_mse']:.4g}, "
            f"linear interpolation {check['interpolation_mse']:.4g}, chunk mean "
            f"{check['chunk_mean_mse']:.4g}: the model {verdict} interpolation"
        )
    return lines


def cluster_lines(report: Mapping[str, Any]) -> list[str]:
    parts = []
    for space, entry in report.items():
        clusters = entry.get("clusters", {}) if isinstance(entry, Mapping) else {}
        if "n_clusters" in clusters:
            parts.append(
                f"{space} {clusters['n_clusters']} clusters, {_share(clusters.get('noise_fraction'))} noise"
            )
    return [f"clusters: {'; '.join(parts)}"] if parts else []


def method_lines(summary: Mapping[str, Any]) -> list[str]:
    methods = summary.get("methods", {})
    if not methods:
        return []
    lines = [
        f"reachable sets over {summary.get('instances', '?')} instances (inclusion, mean final area):"
    ]
    for method, values in methods.items():
        horizon, inclusion = _headline_inclusion(values)
        lines.append(
            f"  {method_label(method):<14} inclusion at {horizon or '?'} {_share(inclusion):>8}   "
            f"mean final area {_area(values.get('mean_final_area')):>10}"
        )
    return lines


def summary_lines(record: RunRecord, error: BaseException | None = None) -> list[str]:
    """The summary of a finished (``error`` None) or failed run, one string per line."""
    saved = record.saved
    status = "failed" if error is not None else "finished"
    lines = [
        RULE,
        f"run {status}: pipelines {', '.join(record.pipelines)} (environment {record.env})",
    ]
    if record.run_id:
        lines.append(
            f"MLflow run: {record.run_name} (id {record.run_id}, experiment {record.experiment_id})"
        )
    if "data_processing_report" in saved:
        lines += data_lines(saved["data_processing_report"])
    lines += encoder_lines(saved.get("training_history"), saved.get("learning_check_report"))
    if "cluster_report" in saved:
        lines += cluster_lines(saved["cluster_report"])
    results = saved.get("evaluation_summary") or saved.get("reachability_summary")
    if results:
        lines += method_lines(results)
    table = next((record.files[d] for d in TABLE_I_DATASETS if d in record.files), None)
    if table:
        lines.append(f"Table I: {table}")
    reports = [record.files[d] for d in REPORT_DATASETS if d in record.files]
    if reports:
        lines.append("reports: " + ", ".join(reports))
    figures = [f for f in record.files.values() if f.endswith(FIGURE_SUFFIXES)]
    if figures:
        lines.append("figures: " + ", ".join(figures))
    if record.run_id and record.tracking_uri:
        lines.append(f"open it: mlflow ui --backend-store-uri {record.tracking_uri}")
        lines.append(
            f"  then http://127.0.0.1:5000/#/experiments/{record.experiment_id}/runs/{record.run_id}"
            f"?{MODEL_TRAINING_VIEW}"
        )
    if error is not None:
        where = f" in node {record.failed_node}" if record.failed_node else ""
        lines.append(f"run failed{where}: {reason(error)}")
    lines.append(RULE)
    return lines


def reason(error: BaseException) -> str:
    """One line: a :class:`~ped_pipeline.errors.UserError`'s message, else the exception's
    type and the first line of its message."""
    if isinstance(error, UserError):
        text = error.message
    else:
        text = f"{type(error).__name__}: {error}"
    return text.strip().splitlines()[0] if text.strip() else type(error).__name__


def _display_path(path: Any, root: Path | None) -> str:
    path = Path(str(path))
    if root is not None:
        try:
            return str(path.relative_to(root))
        except ValueError:
            pass
    return str(path)


class RunSummaryHook:
    """Gathers a :class:`RunRecord` over a run and logs :func:`summary_lines` at its end."""

    def __init__(self) -> None:
        self.record = RunRecord()
        self._catalog = None
        self._context = None

    @hook_impl
    def after_context_created(self, context) -> None:
        self._context = context

    @hook_impl
    def before_pipeline_run(self, run_params: dict[str, Any], pipeline, catalog) -> None:
        run = mlflow.active_run()  # started by kedro-mlflow's before_pipeline_run, called first
        self.record = RunRecord(
            env=environment(self._context) if self._context is not None else str(run_params["env"]),
            pipelines=pipeline_names(run_params),
            project_path=Path(run_params["project_path"])
            if run_params.get("project_path")
            else None,
            run_id=run.info.run_id if run else None,
            run_name=run.info.run_name if run else None,
            experiment_id=run.info.experiment_id if run else None,
            tracking_uri=mlflow.get_tracking_uri() if run else None,
        )
        self._catalog = catalog

    @hook_impl
    def after_dataset_saved(self, dataset_name: str, data: Any, node) -> None:
        if dataset_name in HEADLINE_DATASETS:
            self.record.saved[dataset_name] = data
        filepath = self._filepath(dataset_name)
        if filepath is not None:
            self.record.files[dataset_name] = _display_path(filepath, self.record.project_path)

    @hook_impl
    def on_node_error(self, error: Exception, node) -> None:  # pluggy passes what is named
        self.record.failed_node = node.name

    @hook_impl
    def after_pipeline_run(self, run_params: dict[str, Any], run_result, pipeline, catalog) -> None:
        for line in summary_lines(self.record):
            logger.info(line)

    @hook_impl
    def on_pipeline_error(
        self, error: Exception, run_params: dict[str, Any], pipeline, catalog
    ) -> None:
        for line in summary_lines(self.record, error):
            logger.info(line)

    def _filepath(self, dataset_name: str) -> Any:
        dataset = self._catalog.get(dataset_name) if self._catalog is not None else None
        return getattr(dataset, "_filepath", None)  # file datasets only (memory, metrics: none)
