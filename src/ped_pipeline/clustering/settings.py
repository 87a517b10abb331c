"""The ``cluster:`` parameters (conf/base/parameters_cluster.yml, docs/clusters.md): one section
class per group; every key's type, default (the paper's) and meaning is stated here."""

from __future__ import annotations

from dataclasses import field
from typing import Annotated, Any

from pydantic import Field

from ped_pipeline.parameter_model import section
from ped_pipeline.trajectories import SPLITS

from .features import HISTORY_SPLITS
from .index import METRICS, THRESHOLD_RULES

# The paper's HDBSCAN (docs/method.md §3); ``copy``: never modify the input.
PAPER_HDBSCAN = {
    "min_cluster_size": 5,
    "min_samples": 30,
    "metric": "euclidean",
    "cluster_selection_method": "eom",
    "copy": True,
}


@section("cluster.annoy")
class AnnoySettings:
    """``cluster.annoy``: the nearest-cluster index and its exact check."""

    n_trees: Annotated[int, Field(ge=1, description="Annoy trees")] = 10
    search_k: Annotated[int, Field(description="nodes Annoy inspects per query")] = 1000
    metric: Annotated[str, Field(description=f"{METRICS} (the exact check supports these)")] = (
        "euclidean"
    )
    n_jobs: Annotated[
        int, Field(description="build threads; 1: identical trees for a given seed")
    ] = 1
    block_elements: Annotated[
        int, Field(ge=1, description="exact numpy neighbours: at most this many distances at once")
    ] = 1 << 22


@section("cluster.threshold")
class ThresholdSettings:
    """``cluster.threshold``: one distance threshold per space, set by this rule (recorded in the
    index and the report)."""

    rule: Annotated[
        str,
        Field(description=f"{THRESHOLD_RULES} (the paper: fixed, 3 for both spaces)"),
    ] = "loo_percentile"
    percentile: Annotated[
        float,
        Field(description="of the leave-one-out nearest-neighbour distance of the history chunks"),
    ] = 99.0
    fixed_value: Annotated[float, Field(description="the threshold of rule: fixed")] = 3.0

    def __post_init__(self) -> None:
        if self.rule not in THRESHOLD_RULES:
            raise ValueError(
                f"cluster.threshold.rule={self.rule!r}: expected one of {THRESHOLD_RULES}"
            )


@section("cluster.report")
class ClusterReportSettings:
    """``cluster.report``."""

    silhouette_max_points: Annotated[
        int | None, Field(description="null: all non-noise points; N: a seeded sample of N")
    ] = None


@section("cluster")
class ClusterSettings:
    """The ``cluster:`` section: behaviour clusters and nearest-cluster indexes."""

    seed: Annotated[int, Field(description="Annoy's seed and the report's sampling")] = 42
    history_splits: Annotated[
        tuple[str, ...],
        Field(description="the splits whose tracks are history (docs/method.md §8)"),
    ] = HISTORY_SPLITS
    hdbscan: Annotated[
        dict[str, Any], Field(description="passed unchanged to sklearn.cluster.HDBSCAN")
    ] = field(default_factory=lambda: dict(PAPER_HDBSCAN))
    annoy: AnnoySettings = field(default_factory=AnnoySettings)
    k_nearest: Annotated[
        int,
        Field(
            ge=1,
            description="the paper: label of the single nearest chunk; > 1: majority of the k "
            "nearest",
        ),
    ] = 1
    threshold: ThresholdSettings = field(default_factory=ThresholdSettings)
    report: ClusterReportSettings = field(default_factory=ClusterReportSettings)

    def __post_init__(self) -> None:
        unknown = set(self.history_splits) - set(SPLITS)
        if unknown:
            raise ValueError(
                f"cluster.history_splits {sorted(unknown)} are not splits; expected a subset "
                f"of {SPLITS}"
            )


@section("demo_scoring")
class DemoScoringSettings:
    """The ``demo_scoring:`` parameters: the demo's clusters against its ground truth (the seed of
    the random relabellings is ``cluster.seed``)."""

    ground_truth_columns: Annotated[
        tuple[str, ...], Field(description="columns of demo_ground_truth_chunks")
    ] = ("phase", "oracle_label", "behaviour")
    n_random: Annotated[
        int, Field(ge=0, description="random relabellings (same cluster sizes) beside ARI, purity")
    ] = 10
