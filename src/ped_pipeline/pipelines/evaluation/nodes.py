"""Nodes of the evaluation pipeline: thin adapters of ``ped_pipeline.evaluation``."""

from __future__ import annotations

import dataclasses
import logging

import pandas as pd
from matplotlib.figure import Figure

from ped_pipeline.evaluation.figures import inclusion_vs_area, inclusion_vs_horizon, scenario_figure
from ped_pipeline.evaluation.method_table import MethodResources
from ped_pipeline.evaluation.report import (
    build_table_i,
    evaluation_summary,
    inclusion_area_points,
    methods_present,
    physics_curve,
)
from ped_pipeline.evaluation.scenarios import recompute_sets, table_i_instances, table_i_panels

logger = logging.getLogger(__name__)


def make_table_i(
    reachable_sets: pd.DataFrame,
    method_resources: MethodResources,
    table_i_calibrated: pd.DataFrame | None = None,
) -> tuple[pd.DataFrame, str]:
    """Table I (CSV frame and Markdown) by the rule of ``evaluation.table_i``, its Markdown led by
    the equal-coverage table (``table_i_calibrated``) with each method's ratio to the box."""
    table, markdown = build_table_i(
        reachable_sets,
        method_resources.settings.methods,
        method_resources.evaluation.table_i,
        table_i_calibrated,
    )
    logger.info("Table I:\n%s", markdown)
    return table, markdown


def summarise_evaluation(
    reachable_sets: pd.DataFrame, method_resources: MethodResources
) -> tuple[dict, dict]:
    """The run's headline numbers per method beside the paper's, and the same as MLflow metrics
    (``evaluation.report.evaluation_summary``)."""
    settings = method_resources.settings
    return evaluation_summary(
        reachable_sets,
        method_resources.track_split,
        settings,
        settings.options,
        method_resources.evaluation,
    )


def plot_inclusion_vs_horizon(
    reachable_sets: pd.DataFrame, method_resources: MethodResources
) -> Figure:
    """Inclusion accuracy versus horizon for every method (the paper's figure)."""
    settings = method_resources.settings
    n = reachable_sets["instance_id"].nunique() if len(reachable_sets) else 0
    cv = settings.cv_folds
    return inclusion_vs_horizon(
        reachable_sets,
        methods_present(reachable_sets, settings.methods),
        settings.options.dt,
        title=f"State inclusion accuracy, {n} instances"
        + (f", {cv}-fold CV" if cv else ", test split")
        + f" ({method_resources.evaluation.setting})",
    )


def plot_inclusion_vs_area(
    evaluation_summary: dict,
    compared_evaluation_summaries: list[dict],
    reachable_sets: pd.DataFrame,
    method_resources: MethodResources,
) -> Figure:
    """Inclusion at 4.8 s versus mean final area: this run's methods, the compared runs that
    evaluated the same instances (other settings), the physics bound over
    ``figures.physics_a_max`` and the paper's points."""
    return inclusion_vs_area(
        inclusion_area_points(evaluation_summary, compared_evaluation_summaries),
        physics_curve(
            reachable_sets,
            method_resources.instances,
            method_resources.settings.options,
            method_resources.evaluation.figures.physics_a_max,
        ),
        title=f"Inclusion at 4.8 s vs mean final area ({evaluation_summary['instances']} instances)",
    )


def plot_table_i_scenarios(
    table_i: pd.DataFrame,
    reachable_sets: pd.DataFrame,
    intersection_regions: dict,
    method_resources: MethodResources,
) -> Figure:
    """Each Table I scenario over its intersection's regions: observed past, true future and
    every method's sets at ``evaluation.figures.times``."""
    resources = method_resources
    evaluation = resources.evaluation
    settings = dataclasses.replace(resources.settings, progress=False)
    sets = recompute_sets(
        table_i_instances(table_i),
        resources.instances,
        resources.chunks,
        resources.track_split,
        resources.chunk_labels,
        results=reachable_sets,
        settings=settings,
        options=settings.options,
        methods=resources.method_table(settings),
    )
    return scenario_figure(
        table_i_panels(table_i, sets),
        intersection_regions,
        methods_present(reachable_sets, settings.methods),
        settings.options.dt,
        times=evaluation.figures.times,
        title=f"Table I scenarios ({evaluation.setting})",
        window=evaluation.figures.window,
    )
