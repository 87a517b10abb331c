"""context_clusters on a hand-made bank with hand-made contexts: the group filter, the nearest
clusters within the group, the key chain and its fallback reasons, the context where a matched
chunk's history begins, an unknown context, and the settings' checks."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pandas as pd
import pytest
from test_selection_clusters import _bank

from ped_pipeline.clustering import build_index, raw_vectors
from ped_pipeline.reachability import ReachabilityOptions
from ped_pipeline.selection.clusters import (
    ClusterMethodSettings,
    ClusterResources,
    FittedSpace,
    MethodState,
)
from ped_pipeline.selection.context import FoldContext, InstanceInfo
from ped_pipeline.selection.context_clusters import (
    PLAIN,
    TOO_LITTLE_HISTORY,
    UNKNOWN_CONTEXT,
    ContextClusterSettings,
    context_methods,
    context_resources,
    context_where_history_begins,
)
from ped_pipeline.selection.fallback import OK
from ped_pipeline.selection.history import HistoryBank, heading
from ped_pipeline.selection.methods import methods
from ped_pipeline.selection.prediction import choose
from ped_pipeline.selection.settings import CONTEXT, RAW, SelectionSettings

# Bank position → (signal_state, region, motion) at the chunk's t₀. Positions: the bank's chunk
# order, P0#0, P0#1, P1#0 … P5#1; P0–P2 walk east (cluster 0), P3–P5 north (cluster 1).
BANK_CONTEXT = [
    ("red", "crosswalk", "walking"),  # 0 P0#0
    ("green", "crosswalk", "walking"),  # 1 P0#1
    ("red", "sidewalk", "walking"),  # 2 P1#0
    ("red", "crosswalk", "walking"),  # 3 P1#1
    ("red", "crosswalk", "standing"),  # 4 P2#0
    ("unknown", "crosswalk", "walking"),  # 5 P2#1
    ("red", "crosswalk", "walking"),  # 6 P3#0
    ("red", "sidewalk", "walking"),  # 7 P3#1
    ("green", "sidewalk", "walking"),  # 8 P4#0
    ("red", "crosswalk", "walking"),  # 9 P4#1
    ("red", "road", "standing"),  # 10 P5#0
    ("green", "crosswalk", "walking"),  # 11 P5#1
]
# The scored pedestrians' own contexts (their observed chunks are not in the bank).
OWN_CONTEXT = {
    "A/r/Q#0": ("red", "crosswalk", "walking"),
    "A/r/U#0": ("unknown", "crosswalk", "walking"),
    "A/r/G#0": ("green", "sidewalk", "walking"),
}


@pytest.fixture(scope="module")
def bank() -> HistoryBank:
    """Six walkers of 100 rows (two full chunks each): three eastward at y = 0, 2, 4, three
    northward at x = 50, 52, 54 (test_selection_clusters' bank)."""
    return _bank()


def _chunk_context(bank: HistoryBank) -> pd.DataFrame:
    rows = [
        (cid, cid.split("#")[0], 5.0 * int(cid.split("#")[1]) + 4.9, *ctx)
        for cid, ctx in zip(bank.chunk_id, BANK_CONTEXT, strict=True)
    ] + [(cid, cid.split("#")[0], 4.9, *ctx) for cid, ctx in OWN_CONTEXT.items()]
    table = pd.DataFrame(
        rows, columns=["chunk_id", "track_id", "t0", "signal_state", "region", "motion"]
    )
    return table.assign(crosswalk_arm="unknown")


def _space(bank: HistoryBank, threshold: float | None, n_clusters: int) -> MethodState:
    """The raw space by hand: every bank chunk indexed by its raw vector (no standardiser, so a
    query is its chunk's raw vector), east walkers cluster 0, north walkers cluster 1."""
    vectors = raw_vectors(bank.matched)
    labels = np.repeat([0, 1], 6)
    index = build_index(bank.chunk_id, vectors, labels, n_trees=4)
    index.threshold = threshold
    fitted = FittedSpace(
        "raw",
        "test",
        index=index,
        members={c: np.flatnonzero(labels == c) for c in (0, 1)},
        item_vectors=index.item_vectors(),
    )
    settings = ClusterMethodSettings(n_clusters=n_clusters)
    return MethodState(settings, fitted, heading(bank.matched, at="end"))


def _prepared(
    bank: HistoryBank,
    *,
    history: str = "continuation",
    threshold: float | None = None,
    n_clusters: int = 1,
    table: pd.DataFrame | None | str = "hand",
    **settings,
) -> FoldContext:
    ctx = FoldContext(
        fold=0,
        bank=bank,
        settings=SelectionSettings(methods=(CONTEXT,), history=history),
        options=ReachabilityOptions(),
    )
    ctx.state[RAW] = _space(bank, threshold, n_clusters)  # the table's space method, prepared first
    resources = context_resources(
        ClusterResources(),
        {"space": "raw", **settings},
        _chunk_context(bank) if isinstance(table, str) else table,
    )
    ctx.state[CONTEXT] = context_methods(resources)[CONTEXT].prepare(ctx)
    assert ctx.state[CONTEXT].cluster is ctx.state[RAW]  # the space is reused, not refitted
    return ctx


def _info(chunk_id: str, past: np.ndarray) -> InstanceInfo:
    return InstanceInfo(
        index=0,
        instance_id=chunk_id,
        chunk_id=chunk_id,
        intersection="A",
        track_id=chunk_id.split("#", maxsplit=1)[0],
        fold=0,
        p0=past[-1, :2],
        v0=past[-1, 2:4],
        past=past,
        label="unknown",
        heading=float(heading(past)),
    )


def _select(ctx: FoldContext, chunk_id: str, past: np.ndarray):
    return methods()[CONTEXT].select(_info(chunk_id, past), ctx)


def test_the_group_and_its_nearest_clusters_are_the_hand_derived_chunks(bank):
    east = bank.matched[0]  # the query vector of P0#0: cluster 0 is nearest
    # red/crosswalk/walking: positions 0, 3 (cluster 0) and 6, 9 (cluster 1)
    served = _select(_prepared(bank, min_history=2), "A/r/Q#0", east)
    assert served.reason is None and served.coarser is None
    assert served.index.tolist() == [0, 3] and served.rotation is None
    both = _prepared(bank, min_history=2, n_clusters=2)
    assert _select(both, "A/r/Q#0", east).index.tolist() == [0, 3, 6, 9]


def test_the_key_is_coarsened_along_the_chain_with_its_first_reason(bank):
    east = bank.matched[0]
    expected = {
        # min_history → (served index, coarser step and first reason)
        3: ([0, 2, 3], ("signal_state+motion", TOO_LITTLE_HISTORY)),  # red/walking, cluster 0
        4: ([0, 1, 2, 3, 5], ("motion", TOO_LITTLE_HISTORY)),  # walking, cluster 0
        6: ([0, 1, 2, 3, 4, 5], (PLAIN, TOO_LITTLE_HISTORY)),  # the plain cluster 0
    }
    for min_history, (index, coarser) in expected.items():
        served = _select(_prepared(bank, min_history=min_history), "A/r/Q#0", east)
        assert served.index.tolist() == index and served.coarser == coarser, min_history
    # an unknown signal skips both keys with the signal; no context row at all, every key
    unknown = _select(_prepared(bank, min_history=2), "A/r/U#0", east)
    assert unknown.index.tolist() == [0, 1, 2, 3, 5]
    assert unknown.coarser == ("motion", UNKNOWN_CONTEXT)
    absent = _select(_prepared(bank, min_history=2), "A/r/X#0", east)
    assert absent.index.tolist() == [0, 1, 2, 3, 4, 5] and absent.coarser == (
        PLAIN,
        UNKNOWN_CONTEXT,
    )
    # unknown matching unknown: unknown/crosswalk/walking and unknown/walking hold P2#1 alone
    matched = _select(_prepared(bank, min_history=2, match_unknown=True), "A/r/U#0", east)
    assert matched.coarser == ("motion", TOO_LITTLE_HISTORY)
    # green/sidewalk/walking holds P4#0 only, 50 m away: beyond the threshold; green/walking
    # then has P0#1 (6 m) in cluster 0
    far = _select(_prepared(bank, min_history=1, threshold=10.0), "A/r/G#0", east)
    assert far.index.tolist() == [1] and far.coarser == ("signal_state+motion", "beyond_threshold")


def test_without_a_context_table_every_pedestrian_takes_the_plain_method(bank):
    ctx = _prepared(bank, min_history=1, table=None)
    served = _select(ctx, "A/r/Q#0", bank.matched[0])
    assert served.coarser == (PLAIN, UNKNOWN_CONTEXT)
    assert served.index.tolist() == [0, 1, 2, 3, 4, 5]


def test_a_matched_chunk_takes_the_context_where_its_rows_begin(bank):
    begins = context_where_history_begins(_chunk_context(bank), "matched")
    # P0#1 begins where P0#0 ended; a track's first chunk begins in an unknown context
    assert tuple(begins.loc["A/r/P0#1", ["signal_state", "region", "motion"]]) == BANK_CONTEXT[0]
    assert (begins.loc["A/r/P0#0"] == "unknown").all()
    # red/crosswalk/walking before the chunk: P0#1 (cluster 0) and P3#1 (cluster 1)
    served = _select(_prepared(bank, history="matched", min_history=1), "A/r/Q#0", bank.matched[0])
    assert served.index.tolist() == [1] and served.coarser is None


def test_the_chain_reports_each_step_as_a_fallback_status(bank):
    ctx = _prepared(bank, history="matched", min_history=2)
    east = bank.matched[0]
    outcomes = [
        choose(_info(chunk_id, east), ctx, methods()[CONTEXT].select, steps=5)
        for chunk_id in ("A/r/Q#0", "A/r/Q#0", "A/r/U#0", "A/r/X#0")
    ]
    # matched: Q's group (P0#1 alone in cluster 0) is too small; red/walking before the chunk:
    # P0#1, P1#1 (after red/sidewalk) → served there. U: walking. X: no row, the plain method.
    assert Counter(o.status for o in outcomes) == {
        "fallback_coarser:signal_state+motion": 2,
        "fallback_coarser:motion": 1,
        "fallback_coarser:clusters": 1,
    }
    assert [o.reason for o in outcomes] == [TOO_LITTLE_HISTORY] * 2 + [UNKNOWN_CONTEXT] * 2
    assert all(o.result is not None and o.status != OK for o in outcomes)


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"space": "embedding"}, "space"),
        ({"min_history": 0}, "min_history"),
        ({"keys": [["signal_state", "speed"]]}, "must be distinct columns"),
        ({"keys": [["motion"], ["signal_state", "motion"]]}, "not coarser"),
        ({"keys": []}, "at least one key"),
    ],
)
def test_bad_settings_are_one_line_naming_the_key(params, match):
    with pytest.raises(ValueError, match=match):
        ContextClusterSettings.from_params(params)


def test_a_context_table_without_its_columns_is_refused():
    with pytest.raises(ValueError, match=r"lacks the columns \['motion'\]"):
        context_resources(
            ClusterResources(),
            None,
            pd.DataFrame(
                columns=["chunk_id", "track_id", "t0", "signal_state", "region", "crosswalk_arm"]
            ),
        )
