"""The evaluation's reports: Table I, the run's summary with the paper's numbers beside, and the
points and physics curve of the inclusion-vs-area figure (docs/evaluation.md)."""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict
from typing import Any

import numpy as np
import pandas as pd

from ped_pipeline.reachability import ReachabilityOptions
from ped_pipeline.selection.instances import instance_arrays
from ped_pipeline.selection.physics import physics_bound
from ped_pipeline.selection.settings import SelectionSettings
from ped_pipeline.selection.summary import summarise

from .settings import EvaluationSettings, TableISettings
from .table_i import PAPER_INCLUSION, PAPER_TABLE_I, conditioned_mean, table_i, table_i_markdown

logger = logging.getLogger(__name__)

REPORTED_OPTIONS = ("noise", "input_set", "input_definition", "frame")
# What the evaluation adds to the reachability stage's metrics (which hold the summary's
# inclusion, areas and served share): one MLflow key per fact (docs/runs.md).
METRIC_KEYS = ("conditioned_mean_final_area",)


def require_results(results: pd.DataFrame) -> None:
    """A clear error when no instance was evaluated."""
    if results.empty:
        raise ValueError(
            "reachable_sets is empty: no test instance was evaluated (check "
            "reachability.intersections, the split and the tracks' length)"
        )


def methods_present(results: pd.DataFrame, methods: Sequence[str]) -> list[str]:
    """The methods of ``methods`` (in that order) that have rows in ``results``."""
    present = set(results["method"]) if len(results) else set()
    return [m for m in methods or sorted(present) if m in present]


def build_table_i(
    results: pd.DataFrame,
    methods: Sequence[str],
    settings: TableISettings,
    equal_coverage: pd.DataFrame | None = None,
) -> tuple[pd.DataFrame, str]:
    """Table I (frame and Markdown) by the rule of ``evaluation.table_i``; the Markdown led by
    ``equal_coverage`` (``table_i_calibrated``) where given."""
    require_results(results)
    methods = methods_present(results, methods)
    table = table_i(
        results,
        methods,
        labels=settings.labels,
        reference=settings.reference_method,
        outlier_area=settings.outlier_area,
    )
    return table, table_i_markdown(table, methods, equal_coverage)


def evaluation_summary(
    results: pd.DataFrame,
    track_split: pd.DataFrame,
    selection: SelectionSettings,
    options: ReachabilityOptions,
    evaluation: EvaluationSettings,
) -> tuple[dict, dict]:
    """The run's headline numbers per method (inclusion at 1.0 / 2.4 / 4.8 s, mean, median and
    the paper's conditioned mean final area, served share, fallbacks), how the encoder relates to
    the evaluated tracks, and the paper's numbers beside; plus, as MLflow metrics, what the
    reachability stage's metrics do not hold (``METRIC_KEYS``)."""
    require_results(results)
    summary = summarise(results, options.dt, methods_present(results, selection.methods))
    per_method = {}
    for row in summary.to_dict("records"):
        value, n = conditioned_mean(
            results[results["method"] == row["method"]], evaluation.table_i.outlier_area
        )
        per_method[row["method"]] = {
            **{k: v for k, v in row.items() if k != "method"},
            "conditioned_mean_final_area": value,
            "conditioned_instances": n,
        }
    evaluated = results.drop_duplicates("instance_id")
    report = {
        "setting": evaluation.setting,
        "instances": int(evaluated["instance_id"].nunique()),
        "intersections": sorted(map(str, evaluated["intersection"].unique())),
        "cv_folds": selection.cv_folds,
        "history": selection.history,
        "options": {k: getattr(options, k) for k in REPORTED_OPTIONS},
        "cluster_methods": asdict(evaluation.cluster_methods),
        "encoder": _encoder_report(evaluated, track_split, selection, evaluation),
        "methods": per_method,
        "paper": {"inclusion_4.8s": PAPER_INCLUSION, "table_i": PAPER_TABLE_I},
    }
    metrics: dict[str, Any] = {}
    for m, row in per_method.items():
        for key in METRIC_KEYS:
            value = row.get(key)
            if isinstance(value, float) and math.isfinite(value):
                metrics[f"{m}.{key}"] = {"value": value, "step": 0}
    return json.loads(json.dumps(report, default=_plain)), metrics


def _encoder_report(
    evaluated: pd.DataFrame,
    track_split: pd.DataFrame,
    selection: SelectionSettings,
    evaluation: EvaluationSettings,
) -> dict:
    if evaluation.retrain_encoder and selection.cv_folds:
        return {
            "mode": "retrained per fold",
            "instances_whose_track_trained_the_encoder": None,
            "instances_whose_track_validated_the_encoder": None,
            "note": "each fold's encoder was trained on that fold's history only",
        }
    seen = track_split.set_index("track_id")["split"].reindex(evaluated["track_id"]).to_numpy()
    return {
        "mode": "one encoder",
        "instances_whose_track_trained_the_encoder": int((seen == "train").sum()),
        "instances_whose_track_validated_the_encoder": int((seen == "validation").sum()),
        "note": (
            "the encoder was trained once on the train split (early stopping on the "
            "validation split); with cross-validation the counts above say how many evaluated "
            "instances belong to tracks it saw (self-supervised, but it shaped their space). "
            "HDBSCAN, the index and the raw standardiser are fitted per fold without them."
        ),
    }


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    raise TypeError(f"not JSON: {type(value).__name__}")


def inclusion_area_points(summary: dict, compared: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """One point per method and setting: this run's ``summary`` and every compared summary that
    evaluated the same instances (count, intersections, folds) with another setting."""
    summaries = [summary]
    for other in compared:
        same = (
            other.get("instances") == summary["instances"]
            and other.get("intersections") == summary["intersections"]
            and other.get("cv_folds") == summary["cv_folds"]
            and other.get("setting") != summary["setting"]
        )
        if same:
            summaries.append(other)
        else:
            logger.info(
                "inclusion vs area: %s evaluated other instances or setting, skipped",
                other.get("path", "a compared summary"),
            )
    return pd.DataFrame(
        [
            {
                "method": m,
                "setting": s["setting"],
                "inclusion": row["inclusion_4.8s"],
                "mean_final_area": row["mean_final_area"],
            }
            for s in summaries
            for m, row in s["methods"].items()
            if row.get("inclusion_4.8s") is not None and row.get("mean_final_area")
        ]
    )


def physics_curve(
    results: pd.DataFrame,
    instances: pd.DataFrame,
    options: ReachabilityOptions,
    a_values: Sequence[float],
) -> pd.DataFrame:
    """Inclusion at the last step and mean final area of the physics bound on the evaluated
    instances, for each ``a_max`` of ``a_values``."""
    ids = results["instance_id"].unique()
    chosen = instances.set_index("instance_id").loc[ids].reset_index()
    if chosen.empty or not len(a_values):
        return pd.DataFrame(columns=["a_max", "inclusion", "mean_final_area"])
    p0, v0, truth = instance_arrays(chosen)
    rows = []
    for a in a_values:
        inside, area = physics_bound(
            p0, v0, truth, float(a), dt=options.dt, x0_generators=np.asarray(options.x0_generators)
        )
        rows.append(
            {
                "a_max": float(a),
                "inclusion": float(inside[:, -1].mean()),
                "mean_final_area": area[-1],
            }
        )
    return pd.DataFrame(rows)
