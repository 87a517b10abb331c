"""Nodes of the tianjin_scenarios pipeline: thin adapters of ``ped_pipeline.evaluation.tianjin``."""

from __future__ import annotations

import pandas as pd
from matplotlib.figure import Figure

from ped_pipeline.evaluation.method_table import MethodResources
from ped_pipeline.evaluation.tianjin import tianjin_scenarios


def run_tianjin_scenarios(
    intersection_regions: dict, method_resources: MethodResources
) -> tuple[pd.DataFrame, pd.DataFrame, str, Figure]:
    """The paper's three Tianjin scenario tracks predicted from the other intersections' history
    (``evaluation.scenarios.tianjin_scenarios``): ``scenario_reachable_sets``, the scenario
    table, its Markdown and the figure (a one-line error where the tracks are absent)."""
    resources = method_resources
    return tianjin_scenarios(
        resources.instances,
        resources.chunks,
        resources.track_split,
        resources.chunk_labels,
        intersection_regions,
        selection=resources.settings,
        options=resources.settings.options,
        evaluation=resources.evaluation,
        method_table=resources.method_table,
    )
