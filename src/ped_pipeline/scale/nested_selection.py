"""Nested leave-one-intersection-out selection (docs/calibration.md, "Nested leave-one-intersection-
out"): for each held-out intersection, the setting is chosen on the **other** intersections'
train + validation tracks only, then scored on the held-out intersection's tracks.

Per held-out intersection h:

1. *Selection* (``selection_and_scoring_tables``): the train + validation tracks of every other
   intersection; no table of the selection holds a track of h.
2. *Choice*: every candidate of ``nested_selection.grid`` (the Cartesian product of its values)
   gets the tune pipeline's calibrated-area objective on the selection (``search.calibrated_area``:
   an inner CV by track, cross-conformal λ, the mean calibrated area of ``tune.objective.method``
   at ``tune.objective.coverage``, final step); the smallest wins (ties: the first in grid order).
3. *Default method*: every method of the run in the same inner CV at the chosen setting
   (``inner_cv.inner_cv_gauges``); the caller's rule (``predict.default_method.smallest_method``:
   the smallest calibrated mean area at the objective's coverage, the box unless beaten) names it.
4. *Scoring*: h's tracks predicted with history from the selection tracks only (the engine's plan
   without CV, h's tracks as its test tracks; cluster spaces fitted on that history); split
   conformal λ from the selection's out-of-fold gauges of step 3, applied to h's gauges
   (``bootstrap.calibration_summary``: coverage, calibrated mean area and the ratio to the
   calibrated box with the same v₀, intervals from resampling tracks).

With ``transformer_clusters`` among the methods, its encoder is trained on the selection's tracks
only (train for the weights, validation for the best epoch) and embeds every chunk; the inner folds
of step 3 share it (as the run's CV shares its encoder).
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Annotated, Any

import pandas as pd
from pydantic import Field

from ped_pipeline.errors import UserError
from ped_pipeline.evaluation.bootstrap import calibration_summary
from ped_pipeline.evaluation.calibration import gauge_table
from ped_pipeline.evaluation.fold_encoder import EncoderTraining, FoldEncoder
from ped_pipeline.evaluation.inner_cv import (
    calibrated_mean_areas,
    inner_cv_gauges,
    selection_tracks,
)
from ped_pipeline.evaluation.method_table import ClusterProducts, method_table
from ped_pipeline.evaluation.settings import EvaluationSettings
from ped_pipeline.parameter_model import section
from ped_pipeline.selection.engine import run_methods
from ped_pipeline.selection.settings import TRANSFORMER, ReachabilityConfig

from .search import SECTIONS, SearchData, TuneSettings, calibrated_area, search_data, with_values

logger = logging.getLogger(__name__)

WHERE = "conf/base/parameters_nested_selection.yml"
HELD_OUT_SPLIT = "test"  # the held-out tracks' split in the scoring plan (the engine's test tracks)
# The report's columns (``nested_selection.csv``), one row per held-out intersection × method × level.
REPORT_COLUMNS = (
    "held_out",
    "chosen_setting",
    "method",
    "default",
    "level",
    "n",
    "tracks",
    "calibration_n",
    "coverage",
    "coverage_low",
    "coverage_high",
    "mean_area",
    "mean_area_low",
    "mean_area_high",
    "ratio_to_box",
    "ratio_low",
    "ratio_high",
    "selection_mean_area",
)


# The discrete choices the SinD setting of conf/base was chosen from (docs/calibration.md).
SIND_GRID = {
    "reachability.input_anchor": ["pedestrian", "history"],
    "evaluation.cluster_methods.rotation": ["heading", "none"],
    "evaluation.cluster_methods.n_clusters": [1, 2, 3],
    "cluster.hdbscan.min_samples": [10, 30, 60],
    "reachability.history": ["matched", "continuation"],
}


@section("nested_selection", error=UserError)
class NestedSelectionSettings:
    """The ``nested_selection:`` parameters (conf/base/parameters_nested_selection.yml)."""

    grid: Annotated[
        dict[str, list[Any]],
        Field(
            description="dotted parameter key (train.*, cluster.*, reachability.*, evaluation.*): "
            "the values to try; every combination is one candidate setting"
        ),
    ] = field(default_factory=lambda: dict(SIND_GRID))
    held_out: Annotated[
        list[str] | None,
        Field(
            description="the intersections held out in turn (null: reachability.intersections, "
            "or every intersection of track_split)"
        ),
    ] = None
    levels: Annotated[
        tuple[float, ...],
        Field(description="coverage levels reported on each held-out intersection"),
    ] = (0.90, 0.95, 0.99)

    def __post_init__(self) -> None:
        if not self.grid:
            raise UserError(f"{WHERE}: nested_selection.grid is empty: give at least one key")
        for key, values in self.grid.items():
            if key.split(".")[0] not in SECTIONS or "." not in key:
                raise UserError(
                    f"{WHERE}: nested_selection.grid key {key!r} must start with one of "
                    f"{SECTIONS} and name a parameter, e.g. cluster.hdbscan.min_samples"
                )
            if not values:
                raise UserError(f"{WHERE}: nested_selection.grid.{key} needs a non-empty list")
        if any(not 0 < q < 1 for q in self.levels):
            raise UserError(f"{WHERE}: nested_selection.levels must lie in (0, 1)")


def candidate_grid(grid: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """Every combination of the grid's values, in order (the last key varies fastest)."""
    keys = list(grid)
    return [dict(zip(keys, values, strict=True)) for values in itertools.product(*grid.values())]


def setting_label(values: Mapping[str, Any]) -> str:
    """``input_anchor=pedestrian, rotation=heading, …``: a setting by its keys' last parts."""
    return ", ".join(f"{key.split('.')[-1]}={value}" for key, value in values.items())


@dataclass(frozen=True)
class RunTables:
    """The run's tables the selection and the scoring read."""

    chunks: pd.DataFrame
    track_split: pd.DataFrame
    instances: pd.DataFrame
    chunk_labels: pd.DataFrame | None = None

    def of_tracks(self, track_split: pd.DataFrame) -> RunTables:
        """The tables restricted to the tracks of ``track_split`` (which replaces the split)."""
        kept = set(track_split["track_id"])
        chunks = self.chunks[self.chunks["track_id"].isin(kept)]
        labels = self.chunk_labels
        if labels is not None:
            labels = labels[labels["chunk_id"].isin(set(chunks["chunk_id"]))]
        return RunTables(
            chunks.reset_index(drop=True),
            track_split.reset_index(drop=True),
            self.instances[self.instances["track_id"].isin(kept)].reset_index(drop=True),
            None if labels is None else labels.reset_index(drop=True),
        )


def held_out_intersections(
    track_split: pd.DataFrame, held_out: Sequence[str] | None, evaluated: Sequence[str] | None
) -> list[str]:
    """The intersections held out in turn: ``held_out``, else ``evaluated``
    (``reachability.intersections``), else every intersection of ``track_split``; at least 2."""
    names = list(held_out or evaluated or sorted(track_split["intersection"].unique()))
    unknown = sorted(set(names) - set(track_split["intersection"]))
    if unknown:
        raise UserError(
            f"{WHERE}: nested_selection.held_out names {unknown}, which track_split does not "
            f"hold (it has {sorted(track_split['intersection'].unique())})"
        )
    if len(set(track_split["intersection"])) < 2:
        raise UserError(
            f"{WHERE}: nested leave-one-intersection-out needs at least 2 intersections, "
            f"track_split has {sorted(track_split['intersection'].unique())}"
        )
    return names


def selection_and_scoring_tables(tables: RunTables, held_out: str) -> tuple[RunTables, RunTables]:
    """(selection, scoring) for one held-out intersection. Selection: the train + validation
    tracks of every other intersection. Scoring: those tracks (the history, split kept) and every
    track of ``held_out`` as the engine's test tracks; the other intersections' test tracks are in
    neither."""
    split = tables.track_split
    selection = selection_tracks(split[split["intersection"] != held_out])
    target = split[split["intersection"] == held_out].assign(split=HELD_OUT_SPLIT)
    scoring = pd.concat([selection, target], ignore_index=True)
    logger.info(
        "nested selection, held out %s: selection %d train + validation tracks of %s; %d held-out "
        "tracks scored (%d test tracks of the other intersections left out)",
        held_out,
        len(selection),
        sorted(selection["intersection"].unique()),
        len(target),
        int(((split["intersection"] != held_out) & (split["split"] == "test")).sum()),
    )
    return tables.of_tracks(selection), tables.of_tracks(scoring)


@dataclass(frozen=True)
class HeldOutOutcome:
    """One held-out intersection: the candidates' objectives, the chosen setting, the default
    method, the selection's out-of-fold gauges (every method, at the chosen setting) and the
    held-out tracks' gauges."""

    held_out: str
    candidates: pd.DataFrame
    chosen: dict[str, Any]
    default_method: str
    selection_areas: pd.DataFrame
    selection_gauges: pd.DataFrame
    held_out_gauges: pd.DataFrame


def choose_candidate(objectives: Sequence[float]) -> int:
    """The position of the smallest objective (the first of equal ones); NaN never wins."""
    ranked = [(value, i) for i, value in enumerate(objectives) if not math.isnan(value)]
    if not ranked:
        raise ValueError(f"none of the {len(objectives)} candidates has an objective")
    return min(ranked)[1]


def _products(params: Mapping[str, Any], embeddings: pd.DataFrame | None) -> ClusterProducts:
    """Cluster products without stage indexes: every space fitted on its fold's history."""
    evaluation = EvaluationSettings.from_params(params["evaluation"])
    return ClusterProducts(
        embeddings, None, None, None, params["cluster"], params["train"], evaluation
    )


def _selection_embeddings(
    scoring: RunTables, selection: RunTables, train_params: Mapping[str, Any]
) -> pd.DataFrame:
    """Every scoring chunk embedded by an encoder trained on the selection's tracks only."""
    training = EncoderTraining.from_tables(scoring.chunks, scoring.track_split, train_params)
    vectors = FoldEncoder(training)(set(selection.track_split["track_id"]))
    table = pd.DataFrame(vectors.matrix, columns=[f"e{i}" for i in range(vectors.matrix.shape[1])])
    table.insert(0, "chunk_id", vectors.ids.to_numpy())
    return table


def nested_held_out(  # noqa: PLR0913 (the selection's inputs)
    tables: RunTables,
    held_out: str,
    base: Mapping[str, Any],
    grid: Mapping[str, Sequence[Any]],
    tune: TuneSettings,
    *,
    methods: Sequence[str],
    default_rule: Callable[[pd.DataFrame], str],
    n_jobs: int = 1,
) -> HeldOutOutcome:
    """Steps 1–4 of the module's protocol for ``held_out`` (``base``: ``{section: params}``)."""
    selection, scoring = selection_and_scoring_tables(tables, held_out)
    data: SearchData = search_data(
        selection.chunks,
        selection.track_split,
        selection.instances,
        base["train"],
        "calibrated_area",
    )
    candidates = candidate_grid(grid)
    objectives = []
    for i, values in enumerate(candidates, start=1):
        objectives.append(calibrated_area(with_values(base, values), data, tune, n_jobs=n_jobs))
        logger.info(
            "nested selection, held out %s: candidate %d/%d (%s): %.4g m²",
            held_out,
            i,
            len(candidates),
            setting_label(values),
            objectives[-1],
        )
    chosen = candidates[choose_candidate(objectives)]
    params = with_values(base, chosen)
    settings = ReachabilityConfig.from_params(params["reachability"])
    embeddings = (
        _selection_embeddings(scoring, selection, params["train"])
        if TRANSFORMER in methods
        else None
    )
    products = _products(params, embeddings)
    selection_gauges = inner_cv_gauges(
        selection.instances,
        selection.chunks,
        selection.track_split,
        selection.chunk_labels,
        settings=settings,
        products=products,
        methods=methods,
        inner_folds=tune.inner_folds,
        n_jobs=n_jobs,
    )
    selection_areas = calibrated_mean_areas(selection_gauges, [tune.coverage])
    default = default_rule(selection_areas)
    scored = replace(
        settings,
        methods=list(methods),
        cv_folds=None,
        intersections=[held_out],
        n_jobs=n_jobs,
        backend="process",
        progress=False,
    )
    rows = run_methods(
        scoring.instances,
        scoring.chunks,
        scoring.track_split,
        scoring.chunk_labels,
        settings=scored,
        options=scored.options,
        methods=method_table(
            scored, scoring.instances, scoring.chunks, scoring.track_split, products
        ),
    )
    table = pd.DataFrame(candidates).assign(objective=objectives, chosen=False)
    table.loc[candidates.index(chosen), "chosen"] = True
    logger.info(
        "nested selection, held out %s: chosen %s; default method %s",
        held_out,
        setting_label(chosen),
        default,
    )
    return HeldOutOutcome(
        held_out,
        table.assign(held_out=held_out),
        chosen,
        default,
        selection_areas,
        selection_gauges,
        gauge_table(rows),
    )


def held_out_report(  # noqa: PLR0913 (the report's inputs)
    outcome: HeldOutOutcome,
    levels: Sequence[float],
    *,
    resamples: int = 1000,
    interval: float = 0.90,
    seed: int = 42,
) -> pd.DataFrame:
    """The held-out intersection's rows of the report (:data:`REPORT_COLUMNS`): split conformal
    at the final step, λ from the selection's out-of-fold gauges, applied to the held-out gauges
    (``calibration_summary``: intervals from resampling the tracks of each)."""
    test, calibration = outcome.held_out_gauges, outcome.selection_gauges
    step = int(test["step"].max())
    summary = calibration_summary(
        test[test["step"] == step],
        levels,
        calibration=calibration[calibration["step"] == step],
        resamples=resamples,
        interval=interval,
        seed=seed,
        interval_steps=[step],
    )
    selection_area = outcome.selection_areas.set_index("method")["mean_area"]
    calibration_n = calibration[calibration["step"] == step].groupby("method").size()
    report = summary.rename(
        columns={
            "area_ratio_to_physics": "ratio_to_box",
            "area_ratio_low": "ratio_low",
            "area_ratio_high": "ratio_high",
        }
    ).assign(
        held_out=outcome.held_out,
        chosen_setting=setting_label(outcome.chosen),
        default=lambda t: t["method"] == outcome.default_method,
        calibration_n=lambda t: t["method"].map(calibration_n).astype("Int64"),
        selection_mean_area=lambda t: t["method"].map(selection_area),
    )
    return report[list(REPORT_COLUMNS)].reset_index(drop=True)
