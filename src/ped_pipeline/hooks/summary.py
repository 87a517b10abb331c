"""The last lines of every ``kedro run``: what ran, where it was logged, what it found (first the
methods at equal coverage, each beside the calibrated box, and the predictor's default method),
where the results are and how to open them; a failed run ends with its one-line reason.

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
from typing import Any, NamedTuple

import mlflow
from kedro.framework.hooks import hook_impl

from ped_pipeline.errors import UserError
from ped_pipeline.selection.settings import method_label

from .mlflow_runs import ContextHook, environment, pipeline_names

logger = logging.getLogger("ped_pipeline.summary")

# Outputs whose contents the summary reads; every saved file ending in these is listed by path.
HEADLINE_DATASETS = (
    "data_processing_report",
    "training_history",
    "learning_check_report",
    "cluster_report",
    "reachability_summary",
    "evaluation_summary",
    "calibration_summary",
    "calibration_by_context",
    "default_method_table",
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


def _shown(value: Any, scale: float, unit: str) -> str:
    """``value`` × ``scale`` to one decimal with its unit; ``–`` when there is none."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return f"{scale * value:.1f} {unit}"


# The reports the summary reads, each parsed once (``from_report``) from the dict its stage saves.


@dataclass(frozen=True)
class DataReport:
    """``data_processing_report``: rows read and quarantined, tracks dropped, chunks, the split."""

    rows: int
    recordings: int
    quarantined: int
    by_reason: Mapping[str, int]
    dropped_tracks: int
    chunks: int
    tracks: int
    split: Mapping[str, int]  # train/validation/test → tracks

    @classmethod
    def from_report(cls, report: Mapping[str, Any]) -> DataReport:
        ingest, quarantine = report.get("ingest", {}), report.get("quarantine", {})
        chunking = report.get("chunking", {})
        return cls(
            ingest.get("rows_in", 0),
            len(ingest.get("recordings", [])),
            quarantine.get("entries", 0),
            quarantine.get("by_reason") or {},
            len(report.get("dropped_tracks", {})),
            chunking.get("chunks", 0),
            chunking.get("tracks", 0),
            report.get("split", {}).get("tracks", {}),
        )

    def lines(self) -> list[str]:
        reasons = ", ".join(f"{k}: {v}" for k, v in self.by_reason.items())
        split = "/".join(str(self.split.get(part, 0)) for part in ("train", "validation", "test"))
        return [
            f"data: {self.rows} rows from {self.recordings} recordings; {self.quarantined} rows "
            f"quarantined{f' ({reasons})' if reasons else ''}; {self.dropped_tracks} tracks dropped "
            f"(listed in data_processing_report.json); {self.chunks} chunks of {self.tracks} tracks"
            f"{f' (train/validation/test tracks {split})' if self.split else ''}"
        ]


@dataclass(frozen=True)
class TrainingHistory:
    """``training_history``: the epochs run and the best validation loss."""

    epochs: int
    best_validation_loss: float
    best_epoch: int | None

    @classmethod
    def from_report(cls, history: Mapping[str, Any]) -> TrainingHistory:
        return cls(
            len(history.get("epochs", [])),
            history.get("best_validation_loss", math.nan),
            history.get("best_epoch"),
        )

    def lines(self) -> list[str]:
        return [
            f"encoder: {self.epochs} epochs, best validation loss {self.best_validation_loss:.4g} "
            f"at epoch {self.best_epoch} (from 0)"
        ]


@dataclass(frozen=True)
class LearningCheck:
    """``learning_check_report``: the model's masked-value MSE beside two naive fillers'."""

    model_mse: float
    interpolation_mse: float
    chunk_mean_mse: float
    model_beats_interpolation: bool

    @classmethod
    def from_report(cls, check: Mapping[str, Any]) -> LearningCheck:
        mses = (check["model_mse"], check["interpolation_mse"], check["chunk_mean_mse"])
        return cls(*mses, bool(check.get("model_beats_interpolation")))

    def lines(self) -> list[str]:
        verdict = "beats" if self.model_beats_interpolation else "does NOT beat"
        return [
            f"encoder learning check (masked-value MSE): model {self.model_mse:.4g}, linear "
            f"interpolation {self.interpolation_mse:.4g}, chunk mean {self.chunk_mean_mse:.4g}: "
            f"the model {verdict} interpolation"
        ]


@dataclass(frozen=True)
class ClusterReport:
    """``cluster_report``: the clusters of each clustered space and its share of noise."""

    spaces: Mapping[str, tuple[int, float | None]]  # space → (clusters, noise fraction)

    @classmethod
    def from_report(cls, report: Mapping[str, Any]) -> ClusterReport:
        found = {s: e.get("clusters", {}) for s, e in report.items() if isinstance(e, Mapping)}
        return cls(
            {
                s: (c["n_clusters"], c.get("noise_fraction"))
                for s, c in found.items()
                if "n_clusters" in c
            }
        )

    def lines(self) -> list[str]:
        parts = [
            f"{s} {n} clusters, {_shown(noise, 100, '%')} noise"
            for s, (n, noise) in self.spaces.items()
        ]
        return [f"clusters: {'; '.join(parts)}"] if parts else []


class MethodResult(NamedTuple):
    """A method's inclusion at the longest horizon reported (``inclusion_<t>s``), its final area."""

    method: str
    horizon: str  # "4.8s"; "" when no inclusion is reported
    inclusion: float | None
    mean_final_area: float | None


@dataclass(frozen=True)
class MethodResults:
    """``evaluation_summary`` or ``reachability_summary``: instances and each method's result."""

    instances: int | str
    methods: list[MethodResult]

    @classmethod
    def from_report(cls, summary: Mapping[str, Any]) -> MethodResults:
        methods = []
        for method, values in summary.get("methods", {}).items():
            keys = [k for k in values if k.startswith("inclusion_") and k.endswith("s")]
            key = max(keys, key=lambda k: float(k[len("inclusion_") : -1]), default=None)
            horizon, area = key[len("inclusion_") :] if key else "", values.get("mean_final_area")
            methods.append(MethodResult(method, horizon, values.get(key), area))
        return cls(summary.get("instances", "?"), methods)

    def lines(self) -> list[str]:
        if not self.methods:
            return []
        return [
            f"uncalibrated reachable sets over {self.instances} instances (inclusion, mean final "
            "area):"
        ] + [
            f"  {method_label(m.method):<14} inclusion at {m.horizon or '?'} "
            f"{_shown(m.inclusion, 100, '%'):>8}   mean final area "
            f"{_shown(m.mean_final_area, 1, 'm²'):>10}"
            for m in self.methods
        ]


@dataclass(frozen=True)
class EqualCoverage:
    """``calibration_summary`` at one level and the final step: each method's calibrated
    coverage, mean area and ratio to the calibrated box (the physics bound, the same v₀), with
    the 90 % intervals; and the run's default method (``default_method_table``), if chosen."""

    level: float
    horizon: float  # s
    rows: list[dict]
    default: dict | None

    @classmethod
    def from_tables(
        cls, summary: Any, default_table: Any | None, dt: float = 0.1001
    ) -> EqualCoverage | None:
        if summary is None or len(summary) == 0:
            return None
        chosen = None
        if default_table is not None and len(default_table):
            picked = default_table[default_table["default"].astype(bool)]
            chosen = picked.iloc[0].to_dict() if len(picked) else None
        levels = sorted(float(v) for v in summary["level"].unique())
        level = float(chosen["level"]) if chosen else (0.95 if 0.95 in levels else levels[-1])
        step = int(summary["step"].max())
        at = summary[(summary["step"] == step) & (summary["level"].astype(float) == level)]
        return cls(level, step * dt, at.to_dict("records"), chosen)

    def lines(self) -> list[str]:
        out = []
        if self.rows:
            out.append(
                f"calibrated to {100 * self.level:g} % coverage (final sets at {self.horizon:.1f} s;"
                " area ÷ the calibrated box's, the same v₀; 90 % intervals):"
            )
            for r in sorted(self.rows, key=lambda r: r["mean_area"]):
                ratio = (
                    "the box"
                    if r["method"] == "physics"
                    else f"{r['area_ratio_to_physics']:.2f} × the box "
                    f"[{r['area_ratio_low']:.2f}, {r['area_ratio_high']:.2f}]"
                )
                out.append(
                    f"  {method_label(r['method']):<14} coverage {_shown(r['coverage'], 100, '%'):>8}"
                    f"   mean area {_shown(r['mean_area'], 1, 'm²'):>10}   {ratio}"
                )
        if self.default is not None:
            d = self.default
            out.append(
                f"default answer: {d['method']} at {100 * float(d['level']):g} % (the smallest "
                f"calibrated mean area on the train + validation tracks, inner CV: "
                f"{_shown(d['mean_area'], 1, 'm²')}, {d['ratio_to_box']:.2f} × the box; "
                "08_reporting/default_method.csv)"
            )
        return out


def context_flags(table: Any | None) -> list[str]:
    """The context groups ``calibration_by_context`` flags (at least
    ``calibration.flag_min_instances`` instances, coverage more than ``calibration.flag_shortfall``
    under the level), one line each, or one line saying none is; nothing without the table."""
    if table is None or len(table) == 0:
        return []
    hit = table[table["flagged"].astype(bool)]
    if hit.empty:
        return ["context groups: none flagged (calibration_by_context: coverage per group)"]
    out = [f"context groups flagged, coverage under the level (calibration_by_context): {len(hit)}"]
    out += [
        f"  {r['scheme']:<8} {method_label(r['method']):<14} {r['group']:<20} "
        f"{100 * float(r['level']):g} %: coverage {_shown(r['coverage'], 100, '%')} "
        f"of {int(r['instances'])} instances"
        for r in hit.to_dict("records")
    ]
    return out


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
        lines += DataReport.from_report(saved["data_processing_report"]).lines()
    if saved.get("training_history"):
        lines += TrainingHistory.from_report(saved["training_history"]).lines()
    if saved.get("learning_check_report"):
        lines += LearningCheck.from_report(saved["learning_check_report"]).lines()
    if "cluster_report" in saved:
        lines += ClusterReport.from_report(saved["cluster_report"]).lines()
    equal = EqualCoverage.from_tables(
        saved.get("calibration_summary"), saved.get("default_method_table")
    )
    if equal is not None:
        lines += equal.lines()
    lines += context_flags(saved.get("calibration_by_context"))
    results = saved.get("evaluation_summary") or saved.get("reachability_summary")
    if results:
        lines += MethodResults.from_report(results).lines()
    files = record.files  # display paths: never empty
    listed = {
        "Table I": [files[d] for d in TABLE_I_DATASETS if d in files][:1],
        "reports": [files[d] for d in REPORT_DATASETS if d in files],
        "figures": [f for f in files.values() if f.endswith(FIGURE_SUFFIXES)],
    }
    lines += [f"{label}: {', '.join(paths)}" for label, paths in listed.items() if paths]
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
    return str(path.relative_to(root) if root is not None and path.is_relative_to(root) else path)


class RunSummaryHook(ContextHook):
    """Gathers a :class:`RunRecord` over a run and logs :func:`summary_lines` at its end."""

    def __init__(self) -> None:
        self.record = RunRecord()
        self._catalog = None

    @hook_impl
    def before_pipeline_run(self, run_params: dict[str, Any], pipeline, catalog) -> None:
        run = mlflow.active_run()  # started by kedro-mlflow's before_pipeline_run, called first
        project = run_params.get("project_path")
        self.record = RunRecord(
            env=environment(self._context) if self._context is not None else str(run_params["env"]),
            pipelines=pipeline_names(run_params),
            project_path=Path(project) if project else None,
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
        dataset = self._catalog.get(dataset_name) if self._catalog is not None else None
        filepath = getattr(dataset, "_filepath", None)  # file datasets only (memory, metrics: none)
        if filepath is not None:
            self.record.files[dataset_name] = _display_path(filepath, self.record.project_path)

    @hook_impl
    def on_node_error(self, node) -> None:
        self.record.failed_node = node.name

    @hook_impl
    def after_pipeline_run(self) -> None:  # pluggy passes the arguments a hook names
        for line in summary_lines(self.record):
            logger.info(line)

    @hook_impl
    def on_pipeline_error(self, error: Exception) -> None:
        for line in summary_lines(self.record, error):
            logger.info(line)
