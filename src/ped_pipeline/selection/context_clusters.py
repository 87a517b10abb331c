"""``context_clusters``: history from pedestrians in the same context, and within it by the
behaviour space (docs/selection.md, "Context clusters").

For a pedestrian, the context of its observed chunk at t₀ (``chunk_context``, docs/data.md
"Context": computed from samples at or before t₀) gives a *key*, e.g. signal_state × region ×
motion. The history is the fold's bank chunks whose context has the same key (*the group*), and
within the group the nearest clusters of the cluster method's space (``transformer_clusters``'
embeddings or ``raw_clusters``' raw features, the same fitted space, clusters and threshold:
:func:`~.clusters.prepare_cluster`): the clusters ordered by the distance of their nearest member
*in the group* (``clustering.nearest_member_distances``), each within the space's threshold, the
first ``n_clusters`` of the space method's settings; their group members, filtered and rotated as
that method does (:func:`~.clusters.finish_selection`).

A bank chunk's context is the one *where its history begins*, as the cluster methods' reference
heading: for ``history: continuation`` (the rows after the chunk's end) the chunk's own t₀; for
``history: matched`` (the chunk's own rows) the t₀ of the track's preceding chunk, the row just
before the chunk's first one (``unknown`` for a track's first chunk).

Fewer than ``min_history`` chunks (or none within the threshold, or a pedestrian whose key holds
``unknown``) coarsen the key along ``keys`` (by default drop region, then the signal), then the
plain cluster method. A selection served by a coarser step is status
``fallback_coarser:<step>`` (``signal_state+motion`` …, ``clusters`` for the plain method) with the
first step's reason (``unknown_context``, ``too_little_history``, ``beyond_threshold``,
``filtered_out``), counted in the run's summary as every fallback is.

Without a ``chunk_context`` table every key is ``unknown``: every pedestrian takes the plain
cluster method (``fallback_coarser:clusters``). The pedestrian's own context is its chunk's row of
``chunk_context`` (evaluated chunks) or the predictor's live context of the query
(``InstanceInfo.context``: the signal as the caller sends it, ``unknown`` when absent).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from functools import partial
from typing import Annotated, Any

import numpy as np
import pandas as pd
from pydantic import Field

from ped_pipeline.clustering import nearest_member_distances
from ped_pipeline.parameter_model import section
from ped_pipeline.trajectories.context import UNKNOWN

from .clusters import (
    BEYOND_THRESHOLD,
    NO_VECTOR,
    ClusterResources,
    MethodState,
    finish_selection,
    prepare_cluster,
    select_cluster,
)
from .context import FoldContext, InstanceInfo, Method
from .fallback import Selection
from .settings import CONTEXT, RAW, TRANSFORMER

logger = logging.getLogger(__name__)

SPACES = {"transformer": TRANSFORMER, "raw": RAW}
KEY_COLUMNS = ("signal_state", "region", "crosswalk_arm", "motion")  # chunk_context's categories
DEFAULT_KEYS = (("signal_state", "region", "motion"), ("signal_state", "motion"), ("motion",))
PLAIN = "clusters"  # the last step: the space's cluster method without a context

# Why a step of the key chain did not serve (the row's fallback_reason: the first step's).
UNKNOWN_CONTEXT = "unknown_context"  # the pedestrian's value of a key column is unknown
TOO_LITTLE_HISTORY = "too_little_history"  # fewer than min_history chunks selected


@section("evaluation.context_clusters")
class ContextClusterSettings:
    """``evaluation.context_clusters``: the key chain, the space and the minimum history."""

    keys: Annotated[
        tuple[tuple[str, ...], ...],
        Field(
            description=f"the key (columns of chunk_context among {KEY_COLUMNS}), then each "
            "coarser key tried in turn (each a subset of the one before); after the last, the "
            "plain cluster method"
        ),
    ] = DEFAULT_KEYS
    space: Annotated[
        str,
        Field(
            description=f"{tuple(SPACES)}: the space (and the cluster settings) of "
            "transformer_clusters or raw_clusters"
        ),
    ] = "transformer"
    min_history: Annotated[
        int, Field(description="fewer chunks selected under a key: the next, coarser key")
    ] = 20
    match_unknown: Annotated[
        bool,
        Field(
            description="false: a key holding an unknown value of the pedestrian is skipped; "
            "true: unknown matches unknown history"
        ),
    ] = False

    def __post_init__(self) -> None:
        if self.space not in SPACES:
            raise ValueError(
                f"evaluation.context_clusters.space must be one of {tuple(SPACES)}, got "
                f"{self.space!r}"
            )
        if isinstance(self.min_history, bool) or self.min_history < 1:
            raise ValueError(
                f"evaluation.context_clusters.min_history must be an integer ≥ 1, got "
                f"{self.min_history!r}"
            )
        if not self.keys:
            raise ValueError("evaluation.context_clusters.keys: give at least one key")
        for key in self.keys:
            bad = [c for c in key if c not in KEY_COLUMNS]
            if not key or bad or len(set(key)) != len(key):
                raise ValueError(
                    f"evaluation.context_clusters.keys: {list(key)} must be distinct columns "
                    f"of {KEY_COLUMNS}"
                )
        for finer, coarser in zip(self.keys, self.keys[1:], strict=False):
            if not set(coarser) < set(finer):
                raise ValueError(
                    f"evaluation.context_clusters.keys: {list(coarser)} is not coarser than "
                    f"{list(finer)} (a strict subset)"
                )

    @property
    def method(self) -> str:
        """The cluster method whose space and settings this method uses."""
        return SPACES[self.space]


def step_name(key: tuple[str, ...]) -> str:
    """The label of a key in statuses and logs: its columns joined by ``+``."""
    return "+".join(key)


# ---------------------------------------------------------------------------------- context
def context_where_history_begins(chunk_context: pd.DataFrame, history: str) -> pd.DataFrame:
    """Per chunk id, the key columns of the context where its history begins: its own t₀
    (``continuation``), or the t₀ of the preceding chunk of its track (``matched``; ``unknown``
    for a track's first chunk). Index: chunk_id."""
    columns = list(KEY_COLUMNS)
    table = chunk_context.set_index("chunk_id")[columns].astype(object)
    if history == "continuation":
        return table
    order = chunk_context.sort_values(["track_id", "t0"], kind="stable")
    before = order.groupby("track_id", sort=False)[columns].shift(1)
    before.index = order["chunk_id"].to_numpy()
    return before.astype(object).fillna(UNKNOWN).loc[table.index]


def key_codes(values: pd.DataFrame, key: tuple[str, ...]) -> np.ndarray:
    """One string per row: the row's values of ``key`` joined by ``|`` (missing or NaN:
    unknown)."""
    parts = [values[c].astype(object).fillna(UNKNOWN).astype(str) for c in key]
    joined = parts[0].str.cat(parts[1:], sep="|") if len(parts) > 1 else parts[0]
    return joined.to_numpy(dtype=object)


def step_unknown(key: tuple[str, ...]) -> str:
    """The code of a context unknown in every column of ``key``."""
    return "|".join([UNKNOWN] * len(key))


# ---------------------------------------------------------------------------------- resources
@dataclass
class ContextResources:
    """What ``context_clusters`` needs beyond the fold's bank: the cluster resources (its space),
    its settings and the ``chunk_context`` table (None: every context unknown)."""

    clusters: ClusterResources
    settings: ContextClusterSettings
    chunk_context: pd.DataFrame | None = None


def context_resources(
    clusters: ClusterResources,
    parameters: ContextClusterSettings | Mapping[str, Any] | None,
    chunk_context: pd.DataFrame | None,
) -> ContextResources:
    """Resources from the cluster resources, ``evaluation.context_clusters`` and
    ``chunk_context`` (a table without the key columns or ids is an error naming them)."""
    settings = ContextClusterSettings.from_params(parameters)
    if chunk_context is not None:
        missing = {"chunk_id", "track_id", "t0", *KEY_COLUMNS} - set(chunk_context.columns)
        if missing:
            raise ValueError(f"chunk_context lacks the columns {sorted(missing)}")
        duplicated = chunk_context["chunk_id"].duplicated()
        if duplicated.any():
            raise ValueError(
                f"chunk_context: chunk_id {chunk_context['chunk_id'][duplicated].iloc[0]!r} "
                "appears twice"
            )
    return ContextResources(clusters, settings, chunk_context)


# ---------------------------------------------------------------------------------- per fold
@dataclass
class ContextState:
    """Per fold: the space method's state, each indexed chunk of the bank (position, cluster,
    vector), each key's code per bank position, and each instance's context (by chunk id)."""

    settings: ContextClusterSettings
    cluster: MethodState
    item_position: np.ndarray  # (n,) bank positions of the indexed chunks in the bank
    item_cluster: np.ndarray  # (n,) their clusters
    item_vectors: np.ndarray  # (n, d) their vectors as indexed
    bank_codes: dict[tuple[str, ...], np.ndarray]  # key → (M,) code per bank position
    own_context: pd.DataFrame  # chunk_id → key columns at the chunk's own t₀ (the pedestrian's)


def prepare_context(resources: ContextResources, ctx: FoldContext) -> ContextState:
    """The fold's state: the space method's (reused when the table prepared it for this fold),
    the bank's context codes and the instances' own contexts; logged with the bank chunks
    unknown in every column of the key and those in the space's clusters."""
    settings = resources.settings
    method = settings.method
    cluster = ctx.state.get(method)
    if not isinstance(cluster, MethodState):
        cluster = prepare_cluster(method, resources.clusters, ctx)
    table = resources.chunk_context
    if table is None:
        table = pd.DataFrame(columns=["chunk_id", "track_id", "t0", *KEY_COLUMNS])
    begins = context_where_history_begins(table, ctx.settings.history)
    bank_values = begins.reindex(pd.Index(ctx.bank.chunk_id, dtype=object))
    bank_codes = {key: key_codes(bank_values, key) for key in settings.keys}
    fitted = cluster.space
    position = np.zeros(0, dtype=np.int64)
    item_cluster, item_vectors = np.zeros(0, dtype=np.int64), np.zeros((0, 0))
    if fitted.reason is None:
        at = pd.Index(np.asarray(ctx.bank.chunk_id, dtype=object)).get_indexer(
            np.asarray(fitted.index.chunk_ids, dtype=object)
        )
        keep = at >= 0
        position = at[keep].astype(np.int64)
        item_cluster = np.asarray(fitted.index.clusters, dtype=np.int64)[keep]
        item_vectors = fitted.item_vectors[keep]
    unknown_bank = int((bank_codes[settings.keys[0]] == step_unknown(settings.keys[0])).sum())
    logger.info(
        "context_clusters, fold %d: %s space, %d bank chunks (%d of them unknown in every "
        "column of %s), %d in clusters",
        ctx.fold,
        settings.space,
        len(ctx.bank),
        unknown_bank,
        step_name(settings.keys[0]),
        len(position),
    )
    own = table.set_index("chunk_id")[list(KEY_COLUMNS)].astype(object)
    return ContextState(settings, cluster, position, item_cluster, item_vectors, bank_codes, own)


# ---------------------------------------------------------------------------------- selection
def group_members(state: ContextState, key: tuple[str, ...], code: str) -> np.ndarray:
    """Positions in the item arrays of the indexed bank chunks whose context has ``code``."""
    return np.flatnonzero(state.bank_codes[key][state.item_position] == code)


def select_in_group(
    state: ContextState, info: InstanceInfo, ctx: FoldContext, vector: np.ndarray, items: np.ndarray
) -> Selection:
    """Within a group (``items``: positions in the item arrays), the nearest clusters by the
    distance of their nearest group member, each within the threshold, their group members
    filtered and rotated as the space method does."""
    fitted, settings = state.cluster.space, state.cluster.settings
    clusters, dist = nearest_member_distances(
        vector, state.item_vectors[items], state.item_cluster[items], fitted.index.metric
    )
    threshold = fitted.index.threshold
    if threshold is not None:
        clusters = clusters[dist <= threshold]
    if not len(clusters):
        return Selection.none(BEYOND_THRESHOLD)
    chosen = clusters[: settings.n_clusters]
    in_chosen = items[np.isin(state.item_cluster[items], chosen)]
    index = np.unique(state.item_position[in_chosen])
    return finish_selection(state.cluster, info, ctx.bank, index)


def select_context(info: InstanceInfo, ctx: FoldContext) -> Selection:
    """The pedestrian's history: under its key, or the first coarser key that gives at least
    ``min_history`` chunks, or the plain cluster method (status ``fallback_coarser:<step>``)."""
    state: ContextState = ctx.state[CONTEXT]
    settings, fitted = state.settings, state.cluster.space
    if fitted.reason is not None:
        return Selection.none(fitted.reason)
    vector = fitted.query(info)
    if vector is None:
        return Selection.none(NO_VECTOR)
    if info.context is not None:  # the predictor's query: its live context
        own = pd.Series({c: info.context.get(c, UNKNOWN) for c in KEY_COLUMNS}, dtype=object)
    elif info.chunk_id in state.own_context.index:  # an evaluated chunk: its chunk_context row
        own = state.own_context.loc[info.chunk_id]
    else:
        own = pd.Series(UNKNOWN, index=list(KEY_COLUMNS), dtype=object)
    first_reason = None
    for step, key in enumerate(settings.keys):
        values = [UNKNOWN if pd.isna(own[c]) else str(own[c]) for c in key]
        if UNKNOWN in values and not settings.match_unknown:
            reason = UNKNOWN_CONTEXT
        else:
            items = group_members(state, key, "|".join(values))
            selection = select_in_group(state, info, ctx, vector, items)
            if selection.reason is None and len(selection.index) >= settings.min_history:
                coarser = None if step == 0 else (step_name(key), first_reason)
                return Selection(selection.index, rotation=selection.rotation, coarser=coarser)
            reason = selection.reason or TOO_LITTLE_HISTORY
        first_reason = first_reason or reason
    plain = select_cluster(settings.method, info, _as_space_method(ctx, state))
    if plain.reason is not None:
        return plain
    return Selection(plain.index, rotation=plain.rotation, coarser=(PLAIN, first_reason))


def _as_space_method(ctx: FoldContext, state: ContextState) -> FoldContext:
    """The fold context as the plain space method sees it (its state under its own name)."""
    if ctx.state.get(state.settings.method) is state.cluster:
        return ctx
    return FoldContext(
        ctx.fold,
        ctx.bank,
        ctx.settings,
        ctx.options,
        {**ctx.state, state.settings.method: state.cluster},
    )


def context_methods(resources: ContextResources) -> dict[str, Method]:
    """The ``context_clusters`` entry of a method table."""
    return {CONTEXT: Method(select_context, partial(prepare_context, resources))}
