"""The ``evaluation:`` parameters (docs/evaluation.md): one section class per group; every key's
type, default and meaning is stated here, and an unknown key or a bad value is a one-line error
naming it."""

from __future__ import annotations

from dataclasses import field
from typing import Annotated

from pydantic import Field

from ped_pipeline.parameter_model import section
from ped_pipeline.selection.clusters import ClusterMethodsSettings
from ped_pipeline.selection.context_clusters import ContextClusterSettings

from .table_i import OUTLIER_AREA, REFERENCE_METHOD, TABLE_I_LABELS


@section("evaluation.table_i")
class TableISettings:
    """``evaluation.table_i``: which rows Table I has and how its scenario instances are picked."""

    labels: Annotated[tuple[str, ...], Field(description="the oracle labels of the rows")] = (
        TABLE_I_LABELS
    )
    reference_method: Annotated[
        str, Field(description="its median final area picks each scenario instance")
    ] = REFERENCE_METHOD
    outlier_area: Annotated[
        float, Field(description="m², the paper's conditioned average keeps sets below this")
    ] = OUTLIER_AREA


@section("evaluation.figures")
class FigureSettings:
    """``evaluation.figures``: the drawn sets, the view and the physics curve."""

    times: Annotated[
        tuple[float, ...], Field(description="s, sets drawn in the scenario figures")
    ] = (1.0, 2.0, 3.0, 4.8)
    window: Annotated[float, Field(description="m of view around each scenario's trajectory")] = (
        12.0
    )
    physics_a_max: Annotated[
        tuple[float, ...],
        Field(description="a_max values of the physics-bound curve of inclusion vs area"),
    ] = (0.1, 0.25, 0.5, 0.75, 1.0)


@section("evaluation.scenarios")
class ScenarioSettings:
    """``evaluation.scenarios``: the paper's Table I tracks (held out by the sind environment)."""

    intersections: Annotated[
        tuple[str, ...],
        Field(description="evaluated alone, history from every other intersection"),
    ] = ("Tianjin",)
    frame: Annotated[
        str, Field(description="relative: other intersections' chunks translated to p0")
    ] = "relative"
    chunks: Annotated[dict[str, str], Field(description="the scenario chunk of each row")] = field(
        default_factory=lambda: {
            "cross_illegal": "Tianjin/scenarios/cross_illegal/P18#4",
            "cross_now": "Tianjin/scenarios/cross_now/P24#3",
            "not_cross": "Tianjin/scenarios/not_cross/P33#26",
        }
    )


@section("evaluation.cv")
class CrossValidationSettings:
    """``evaluation.cv``: the encoder of the cross-validation folds."""

    retrain_encoder: Annotated[
        bool,
        Field(
            description="true: a new encoder per CV fold on its history (slow); false: the one "
            "encoder reused, reported so"
        ),
    ] = False


@section("evaluation")
class EvaluationSettings:
    """The ``evaluation:`` section."""

    setting: Annotated[
        str, Field(description="name of this configuration in figures and summaries")
    ] = "defaults"
    cluster_methods: ClusterMethodsSettings = field(default_factory=ClusterMethodsSettings)
    context_clusters: ContextClusterSettings = field(default_factory=ContextClusterSettings)
    cv: CrossValidationSettings = field(default_factory=CrossValidationSettings)
    table_i: TableISettings = field(default_factory=TableISettings)
    figures: FigureSettings = field(default_factory=FigureSettings)
    scenarios: ScenarioSettings = field(default_factory=ScenarioSettings)

    @property
    def retrain_encoder(self) -> bool:
        """``cv.retrain_encoder``."""
        return self.cv.retrain_encoder
