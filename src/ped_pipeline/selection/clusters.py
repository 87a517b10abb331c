"""The cluster selectors of the paper: non-encoded (``raw_clusters``) and transformer
(``transformer_clusters``) behaviour clusters choose the history of data-driven reachability.

For a pedestrian, the query vector of its observed chunk (raw space: the time mean of the six
features, standardised; transformer space: its embedding) is assigned to the nearest cluster with
the space's Annoy index and distance threshold (the paper's rule, ``ClusterIndex.assign``); the
history is the full chunks of that cluster (``n_clusters`` > 1: the k nearest clusters merged,
ordered by their nearest member; with ``union: true`` each of them gives its own history and the
sets are the union of their sets, :mod:`.unions`). Options: rotation of every chunk to the pedestrian's heading
(docs/method.md §8), a location filter and a heading filter. A query beyond the threshold returns
``Selection.none("beyond_threshold")`` and the fallback chain of ``ped_pipeline.selection`` takes it.

Where the spaces come from, per fold of the evaluation (:func:`prepare_space`):

* no cross-validation, cluster stage products given (:class:`ClusterResources`): the cluster
  pipeline's indexes (fitted on train + validation = the fold's history) and the raw standardiser;
  the transformer query is the ``embeddings`` row of the observed chunk;
* cross-validation (or no stage products): the raw standardiser, HDBSCAN and the Annoy index (with
  the threshold rule of ``cluster.threshold``) are fitted on the fold's history bank; embeddings
  come from the one trained encoder (reused across folds, reported so) or, with
  ``cv.retrain_encoder``, from an encoder retrained on the fold's history
  (``ClusterResources.fold_embeddings``, e.g. ``evaluation.fold_encoder.FoldEncoder``).

:func:`cluster_methods` turns fitted :class:`ClusterResources` into the two entries of a method
table (``selection.methods.methods``); each fold's fitted state travels in ``ctx.state`` to the
worker processes.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from dataclasses import field as dataclass_field
from functools import partial
from typing import Annotated, Any

import numpy as np
import pandas as pd
from pydantic import Field

from ped_pipeline.clustering import (
    ClusterIndex,
    ClusterMembers,
    ClusterSettings,
    Standardiser,
    fit_cluster_space,
    raw_vectors,
    space_vectors,
)
from ped_pipeline.parameter_model import section
from ped_pipeline.reachability import Zonotope
from ped_pipeline.trajectories import FEATURES, track_of

from .baseline import passes_through
from .context import FoldContext, InstanceInfo, Method
from .fallback import Selection
from .history import HistoryBank, heading, wrap_angle
from .settings import RAW, TRANSFORMER

logger = logging.getLogger(__name__)

SPACE_OF = {RAW: "raw", TRANSFORMER: "transformer"}
ROTATIONS = ("none", "heading")
RAW_SPACES = ("standardised", "raw_units")

# Fallback reasons of these methods (the chain records them as ``fallback_*:<reason>``).
BEYOND_THRESHOLD = "beyond_threshold"
NO_CLUSTERS = "no_clusters"  # HDBSCAN found no cluster (or could not run) on this history
NO_EMBEDDINGS = "no_embeddings"  # the transformer space has no embeddings (no encoder output)
NO_VECTOR = "no_vector"  # the observed chunk has no embedding
FILTERED_OUT = "filtered_out"  # the location / heading filter left no chunk
NO_DATA = "no_data"  # the chosen clusters hold no full history chunk


# ---------------------------------------------------------------------------------- settings
@section("evaluation.cluster_methods")
class ClusterMethodSettings:
    """Options of one cluster selector (``evaluation.cluster_methods``; docs/evaluation.md)."""

    n_clusters: Annotated[
        int,
        Field(
            description="the k nearest clusters whose chunks are merged (the paper: 1); a cluster "
            "counts only if its nearest member is within the space's distance threshold"
        ),
    ] = 1
    rotation: Annotated[
        str,
        Field(
            description=f"{ROTATIONS}: none (paper), or each chunk rotated about its row 0 by the "
            "pedestrian's heading minus the chunk's reference heading (needs frame: relative)"
        ),
    ] = "none"
    location_filter: Annotated[
        tuple[tuple[float, ...], ...] | None,
        Field(
            description="null, or generators G (2, q): keep only chunks of the pedestrian's "
            "intersection whose polyline passes through <p0, G> (absolute coordinates)"
        ),
    ] = None
    heading_tolerance: Annotated[
        float | None,
        Field(
            description="null, or rad: keep only chunks whose reference heading is within it of "
            "the pedestrian's heading (wrapped at ±π; an undefined heading passes)"
        ),
    ] = None
    raw_space: Annotated[
        str,
        Field(
            description=f"{RAW_SPACES}: the cluster stage's space, or the paper's metres, m/s, "
            "m/s²; used wherever the raw space is fitted here (cross-validation)"
        ),
    ] = "standardised"
    union: Annotated[
        bool,
        Field(
            description="false: the k nearest clusters' chunks are one history (one set per "
            "step); true: each cluster its own history and set, the answer per step their union "
            '(docs/selection.md, "Unions")'
        ),
    ] = False

    def __post_init__(self) -> None:
        if not isinstance(self.union, bool):
            raise ValueError(f"union must be true or false, got {self.union!r}")
        if isinstance(self.n_clusters, bool) or self.n_clusters < 1:
            raise ValueError(f"n_clusters must be an integer ≥ 1, got {self.n_clusters!r}")
        if self.rotation not in ROTATIONS:
            raise ValueError(f"rotation must be one of {ROTATIONS}, got {self.rotation!r}")
        if self.raw_space not in RAW_SPACES:
            raise ValueError(f"raw_space must be one of {RAW_SPACES}, got {self.raw_space!r}")
        if self.location_filter is not None:
            g = np.asarray(self.location_filter, dtype=np.float64)
            if g.ndim != 2 or g.shape[0] != 2:
                raise ValueError(
                    f"location_filter must be a (2, q) generator matrix, got {g.shape}"
                )
        if self.heading_tolerance is not None and not self.heading_tolerance > 0:
            raise ValueError(f"heading_tolerance must be > 0 rad, got {self.heading_tolerance!r}")


@section("evaluation.cluster_methods")
class ClusterMethodsSettings(ClusterMethodSettings):
    """The ``evaluation.cluster_methods`` section: the options both cluster selectors share, and
    per method the ones it overrides."""

    overrides: Annotated[
        dict[str, dict[str, Any]],
        Field(description="per method, e.g. {transformer_clusters: {n_clusters: 2}}"),
    ] = dataclass_field(default_factory=dict)

    def __post_init__(self) -> None:
        super().__post_init__()
        unknown = set(self.overrides) - set(SPACE_OF)
        if unknown:
            raise ValueError(f"cluster_methods.overrides: unknown methods {sorted(unknown)}")
        self.per_method()  # each method's options are checked too

    def per_method(self) -> dict[str, ClusterMethodSettings]:
        """Settings per method: the shared keys, then the method's own overrides."""
        shared = {f.name: getattr(self, f.name) for f in fields(ClusterMethodSettings)}
        return {
            m: ClusterMethodSettings.from_params({**shared, **(self.overrides.get(m) or {})})
            for m in SPACE_OF
        }


def method_settings(
    parameters: ClusterMethodsSettings | Mapping[str, Any] | None,
) -> dict[str, ClusterMethodSettings]:
    """``evaluation.cluster_methods`` (settings or their parameters) → settings per method."""
    if not isinstance(parameters, ClusterMethodsSettings):
        parameters = ClusterMethodsSettings.from_params(parameters)
    return parameters.per_method()


# ---------------------------------------------------------------------------------- resources
@dataclass(frozen=True)
class VectorTable:
    """Vectors by chunk id: ``ids`` (N,), ``matrix`` (N, d)."""

    ids: pd.Index
    matrix: np.ndarray

    @classmethod
    def from_frame(cls, table: pd.DataFrame, name: str = "vectors") -> VectorTable:
        """chunk_id + float columns (``embeddings``: e0..e127) → table; a duplicate id or a
        non-finite value is an error (``clustering.space_vectors``)."""
        if "chunk_id" not in table.columns:
            raise ValueError(f"{name}: the table has no chunk_id column")
        ids = table["chunk_id"].to_numpy()
        return cls(pd.Index(ids.astype(str)), space_vectors(table, ids, name))

    def get(self, chunk_id: str) -> np.ndarray | None:
        try:  # a hash lookup (ids are unique); get_indexer costs ~1 ms per call in pandas' checks
            at = self.ids.get_loc(chunk_id)
        except KeyError:
            return None
        return self.matrix[at]

    def take(self, chunk_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(found mask (M,), vectors of the found ones (m, d))."""
        at = self.ids.get_indexer(np.asarray(chunk_ids, dtype=object))
        return at >= 0, self.matrix[at[at >= 0]]


@dataclass
class ClusterResources:
    """What the cluster selectors need beyond the fold's history bank.

    Attributes:
        settings: per method (:func:`method_settings`).
        cluster_params: the ``cluster`` parameters (hdbscan, annoy, threshold, k_nearest, seed),
            used to fit a space on a fold.
        embeddings: the encoder's embedding of every chunk (``embeddings``), or None.
        stage_indexes: ``{"raw" | "transformer": ClusterIndex}`` of the cluster pipeline.
        raw_standardiser: the cluster pipeline's raw standardiser (``raw_feature_standardiser``).
        use_stage: use the stage products (only without cross-validation, see
            :func:`cluster_resources`).
        test_tracks: the tracks of the test split (a stage index must hold none of them).
        fold_history: ``{fold: history track ids}`` of the evaluation's plan (for retraining).
        fold_embeddings: history track ids → the embeddings of an encoder retrained on them
            (``evaluation.cv.retrain_encoder``), or None: the transformer space uses
            ``embeddings``.
        fold_log: one record per fold and space fitted (clusters, noise, threshold, source).
    """

    settings: dict[str, ClusterMethodSettings] = field(
        default_factory=lambda: method_settings(None)
    )
    cluster_params: ClusterSettings = field(default_factory=ClusterSettings)
    embeddings: VectorTable | None = None
    stage_indexes: dict[str, ClusterIndex] = field(default_factory=dict)
    raw_standardiser: Standardiser | None = None
    use_stage: bool = False
    test_tracks: frozenset = frozenset()
    fold_history: dict[int, set] = field(default_factory=dict)
    fold_embeddings: Callable[[set], VectorTable] | None = None
    fold_log: list[dict] = field(default_factory=list)

    @property
    def encoder_mode(self) -> str:
        """How the transformer space's encoder relates to the folds (reported)."""
        if self.fold_embeddings is not None:
            return "retrained per fold on the fold's history"
        if self.embeddings is None:
            return "none (no embeddings)"
        return "one encoder for all folds (trained once on the train split)"


def cluster_resources(
    *,
    method_params: ClusterMethodsSettings | Mapping[str, Any] | None,
    cluster_params: ClusterSettings | Mapping[str, Any] | None,
    embeddings: pd.DataFrame | None = None,
    raw_standardiser: Mapping[str, Any] | None = None,
    raw_index: ClusterIndex | None = None,
    transformer_index: ClusterIndex | None = None,
    track_split: pd.DataFrame | None = None,
    cv_folds: int | None = None,
    fold_history: Mapping[int, set] | None = None,
    fold_embeddings: Callable[[set], VectorTable] | None = None,
) -> ClusterResources:
    """Resources from the pipeline's datasets and parameters.

    The cluster stage's index of a space is used only when it describes exactly the history of
    the single fold: no cross-validation and ``cluster.history_splits`` = train + validation (and,
    for the raw space, ``raw_space: standardised``); otherwise the space is fitted per fold.
    """
    cluster = ClusterSettings.from_params(cluster_params)
    settings = method_settings(method_params)
    history_splits = set(cluster.history_splits)
    stage = {
        name: index
        for name, index in (("raw", raw_index), ("transformer", transformer_index))
        if index is not None
    }
    use_stage = cv_folds is None and history_splits == {"train", "validation"} and bool(stage)
    if cv_folds is None and not use_stage:
        logger.info("cluster methods: stage indexes not usable here, spaces fitted on the history")
    test_tracks = (
        frozenset(track_split.loc[track_split["split"] == "test", "track_id"])
        if track_split is not None
        else frozenset()
    )
    return ClusterResources(
        settings=settings,
        cluster_params=cluster,
        embeddings=None if embeddings is None else VectorTable.from_frame(embeddings, "embeddings"),
        stage_indexes=stage,
        raw_standardiser=None
        if raw_standardiser is None
        else Standardiser.from_dict(dict(raw_standardiser)),
        use_stage=use_stage,
        test_tracks=test_tracks,
        fold_history=dict(fold_history or {}),
        fold_embeddings=fold_embeddings,
    )


# ---------------------------------------------------------------------------------- one space
@dataclass
class FittedSpace:
    """A space ready for queries on one fold.

    Attributes:
        space: ``raw`` or ``transformer``.
        source: where the clusters come from (``cluster stage`` or ``fitted on the fold``).
        index: the Annoy index with its threshold (None when unavailable).
        members: cluster id → positions in the fold's bank (full chunks only).
        item_vectors: the indexed vectors (n, d) for the exact k-nearest-clusters ordering.
        grouped: ``item_vectors`` grouped by cluster (:meth:`grouped_members`, made once).
        standardiser: raw space: how a query is scaled (None: raw units).
        vectors: transformer space: chunk_id → embedding.
        reason: why the space cannot answer (then every query falls back with it).
    """

    space: str
    source: str
    index: ClusterIndex | None = None
    members: dict[int, np.ndarray] = field(default_factory=dict)
    item_vectors: np.ndarray | None = None
    standardiser: Standardiser | None = None
    vectors: VectorTable | None = None
    reason: str | None = None
    grouped: ClusterMembers | None = field(default=None, repr=False, compare=False)

    def grouped_members(self) -> ClusterMembers:
        """The indexed vectors grouped by cluster, for each cluster's distance to a query: made
        on first use and kept (copies made with ``dataclasses.replace`` share it)."""
        if self.grouped is None:
            self.grouped = ClusterMembers.of(
                self.item_vectors, np.asarray(self.index.clusters), self.index.metric
            )
        return self.grouped

    def query(self, info: InstanceInfo) -> np.ndarray | None:
        """The query vector of the pedestrian's observed chunk (None: no vector): raw space, the
        chunk's ``raw_vectors`` (the same function as the history chunks'), scaled as the space;
        transformer space, the chunk's row of the embeddings (``encoder.embed_raw_chunks``, as
        every history chunk's)."""
        if self.space == "raw":
            mean = raw_vectors(info.past[None])[0]
            return mean if self.standardiser is None else self.standardiser.transform(mean)
        return None if self.vectors is None else self.vectors.get(info.chunk_id)

    def record(self, fold: int) -> dict[str, Any]:
        """A JSON-ready summary of this fold's space (for the log and the report)."""
        clusters = [] if self.index is None else self.index.clusters
        return {
            "fold": fold,
            "space": self.space,
            "source": self.source,
            "reason": self.reason,
            "n_clusters": int(len(np.unique(clusters))),
            "indexed_chunks": int(len(clusters)),
            "usable_member_chunks": int(sum(len(m) for m in self.members.values())),
            "threshold": None if self.index is None else self.index.threshold,
        }


def _members(index: ClusterIndex, bank_ids: np.ndarray) -> dict[int, np.ndarray]:
    """Cluster → bank positions of its indexed chunks that are full chunks of the bank."""
    position = pd.Index(np.asarray(bank_ids, dtype=object)).get_indexer(
        np.asarray(index.chunk_ids, dtype=object)
    )
    keep = position >= 0
    clusters, positions = np.asarray(index.clusters)[keep], position[keep]
    return {int(c): np.sort(positions[clusters == c]) for c in np.unique(clusters)}


def prepare_space(space: str, ctx: FoldContext, resources: ClusterResources) -> FittedSpace:
    """The space of one fold: the cluster stage's (no CV) or fitted on the fold's history bank."""
    bank = ctx.bank
    raw_units = resources.settings[RAW].raw_space == "raw_units"
    if (
        resources.use_stage
        and space in resources.stage_indexes
        and not (space == "raw" and raw_units)
    ):
        index = resources.stage_indexes[space]
        leaked = set(track_of(index.chunk_ids)) & resources.test_tracks
        if leaked:
            raise ValueError(
                f"the {space} cluster index holds chunks of {len(leaked)} test tracks "
                f"(e.g. {sorted(leaked)[0]!r}): it cannot serve this evaluation"
            )
        fitted = FittedSpace(
            space, "cluster stage", index=index, members=_members(index, bank.chunk_id)
        )
        if space == "raw":
            fitted.standardiser = resources.raw_standardiser
            if fitted.standardiser is None:
                raise ValueError("the raw cluster index needs raw_feature_standardiser")
        elif resources.embeddings is None:
            fitted.reason = NO_EMBEDDINGS
        else:
            fitted.vectors = resources.embeddings
        return _finish(fitted)

    source = "fitted on the fold"
    standardise = None
    if space == "raw":
        vectors = raw_vectors(bank.matched) if len(bank) else np.zeros((0, len(FEATURES)))
        standardise = None if raw_units else FEATURES
        fitted = FittedSpace(space, source)
    else:
        table = resources.embeddings
        if resources.fold_embeddings is not None:
            table = resources.fold_embeddings(resources.fold_history[ctx.fold])
            source = "fitted on the fold, encoder retrained on the fold"
        if table is None:
            return FittedSpace(space, source, reason=NO_EMBEDDINGS)
        found, vectors = table.take(bank.chunk_id)
        if not found.all():
            raise ValueError(
                f"embeddings lack {int((~found).sum())} history chunks, "
                f"e.g. {bank.chunk_id[~found][0]!r}: run the embed pipeline on these chunks"
            )
        fitted = FittedSpace(space, source, vectors=table)
    try:
        cluster_space = fit_cluster_space(
            bank.chunk_id, vectors, resources.cluster_params, standardise=standardise
        )
    except ValueError as error:
        logger.warning("fold %d, %s space: no clusters (%s)", ctx.fold, space, error)
        fitted.reason = NO_CLUSTERS
        return fitted
    fitted.standardiser = cluster_space.standardiser
    fitted.index = cluster_space.index
    fitted.members = _members(cluster_space.index, bank.chunk_id)
    return _finish(fitted)


def _finish(fitted: FittedSpace) -> FittedSpace:
    if fitted.index is None or len(fitted.index) == 0:
        fitted.reason = fitted.reason or NO_CLUSTERS
        return fitted
    fitted.item_vectors = fitted.index.item_vectors()
    fitted.grouped_members()  # made before any copy of the space (a frame copies it), so shared
    return fitted


def nearest_clusters(fitted: FittedSpace, vector: np.ndarray, n_clusters: int) -> list[int]:
    """The clusters a query gets: the index's rule (single nearest chunk, or its k-nearest vote)
    and threshold for the first; then, for ``n_clusters`` > 1, the next clusters by the exact
    distance of their nearest member, each within the threshold. Empty: beyond the threshold."""
    index = fitted.index
    assignment = index.assign(np.asarray(vector, dtype=np.float64)[None, :])
    if not assignment.accepted[0]:
        return []
    chosen = [int(assignment.cluster[0])]
    if n_clusters == 1:
        return chosen
    clusters, dist = fitted.grouped_members().nearest(vector)
    for c, d in zip(clusters.tolist(), dist.tolist(), strict=True):
        if len(chosen) >= n_clusters:
            break
        if c in chosen or (index.threshold is not None and d > index.threshold):
            continue
        chosen.append(c)
    return chosen


# ---------------------------------------------------------------------------------- the method
@dataclass
class MethodState:
    """Per fold: the method's settings, its fitted space and each bank chunk's reference heading
    (the heading where its history begins: start of the chunk for ``matched``, its end — the
    place it was matched by — for ``continuation``)."""

    settings: ClusterMethodSettings
    space: FittedSpace
    reference_heading: np.ndarray


def prepare_cluster(method: str, resources: ClusterResources, ctx: FoldContext) -> MethodState:
    """The per-fold state of a cluster method: its space (:func:`prepare_space`), logged in
    ``resources.fold_log``, and each bank chunk's reference heading."""
    settings = resources.settings[method]
    if settings.rotation == "heading" and ctx.options.frame != "relative":
        raise ValueError(f"{method}: rotation 'heading' needs options.frame 'relative'")
    fitted = prepare_space(SPACE_OF[method], ctx, resources)
    record = {"method": method, **fitted.record(ctx.fold)}
    resources.fold_log.append(record)
    logger.info(
        "%s, fold %d: %s, %d clusters over %d usable chunks, threshold %s%s",
        method,
        ctx.fold,
        record["source"],
        record["n_clusters"],
        record["usable_member_chunks"],
        record["threshold"],
        f" ({fitted.reason})" if fitted.reason else "",
    )
    at = "end" if ctx.settings.history == "continuation" else "start"
    reference = heading(ctx.bank.matched, at=at) if len(ctx.bank) else np.zeros(0)
    return MethodState(settings, fitted, reference)


def select_cluster(method: str, info: InstanceInfo, ctx: FoldContext) -> Selection:
    """The chunks of the nearest cluster(s) of the pedestrian, filtered and rotated as set."""
    state: MethodState = ctx.state[method]
    fitted, settings = state.space, state.settings
    if fitted.reason is not None:
        return Selection.none(fitted.reason)
    vector = fitted.query(info)
    if vector is None:
        return Selection.none(NO_VECTOR)
    clusters = nearest_clusters(fitted, vector, settings.n_clusters)
    if not clusters:
        return Selection.none(BEYOND_THRESHOLD)
    members = [fitted.members.get(c, np.zeros(0, np.int64)) for c in clusters]
    if settings.union and len(clusters) > 1:  # each cluster its own part of the union
        parts = [
            finish_selection(state, info, ctx.bank, np.unique(m.astype(np.int64))) for m in members
        ]
        kept = tuple(p for p in parts if p.reason is None)
        if not kept:  # the nearest cluster's reason
            return parts[0]
        return kept[0] if len(kept) == 1 else Selection(parts=kept)
    return finish_selection(
        state, info, ctx.bank, np.unique(np.concatenate(members).astype(np.int64))
    )


def finish_selection(
    state: MethodState, info: InstanceInfo, bank: HistoryBank, index: np.ndarray
) -> Selection:
    """Chosen bank positions → the method's selection: the location and heading filters and the
    rotation of its settings (``no_data`` without chunks, ``filtered_out`` when the filters leave
    none)."""
    settings = state.settings
    if len(index) == 0:
        return Selection.none(NO_DATA)
    if settings.location_filter is not None:
        own = index[bank.intersection[index] == info.intersection]
        zone = Zonotope(info.p0, np.asarray(settings.location_filter, dtype=np.float64))
        index = own[passes_through(bank.lines[own], bank.bounds[own], zone)]
    reference = state.reference_heading[index]
    if settings.heading_tolerance is not None and np.isfinite(info.heading):
        gap = np.abs(wrap_angle(reference - info.heading))
        keep = ~np.isfinite(reference) | (gap <= settings.heading_tolerance)
        index, reference = index[keep], reference[keep]
    if len(index) == 0:
        return Selection.none(FILTERED_OUT)
    rotation = None
    if settings.rotation == "heading":
        rotation = wrap_angle(info.heading - reference)  # NaN (no heading): chunk left as it is
    return Selection(index=index, rotation=rotation)


def cluster_methods(resources: ClusterResources) -> dict[str, Method]:
    """The two cluster methods of a method table, fitted per fold from ``resources``."""
    return {
        name: Method(partial(select_cluster, name), partial(prepare_cluster, name, resources))
        for name in (RAW, TRANSFORMER)
    }
