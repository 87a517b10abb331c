"""The method table: every selection method by name, built from the fitted resources and passed
to the engine (``engine.run_methods``). Physics is the engine's own (no history, no table entry).

Built in: ``baseline`` (history through X₀ around p₀), ``labeling`` (the oracle's label, location
and heading filter), ``all_history`` (every chunk of the intersection); the cluster methods
``raw_clusters`` and ``transformer_clusters`` come from :class:`~.clusters.ClusterResources`,
``context_clusters`` (one of their spaces within the pedestrian's context group) from
:class:`~.context_clusters.ContextResources`.
"""

from __future__ import annotations

from .baseline import baseline_candidates
from .clusters import ClusterResources, cluster_methods
from .context import FoldContext, InstanceInfo, Method
from .context_clusters import ContextResources, context_methods, context_resources
from .fallback import NO_OWN_HISTORY, Selection
from .oracle import UNAVAILABLE, labeling_candidates
from .settings import LABELING


def _nothing(info: InstanceInfo, ctx: FoldContext) -> Selection:
    """No own-intersection chunk passed: ``no_data``, or :data:`NO_OWN_HISTORY` when the bank
    holds no chunk of the pedestrian's intersection at all (``cv_by: intersection``)."""
    own = len(ctx.bank.of_intersection(info.intersection))
    return Selection.none("no_data" if own else NO_OWN_HISTORY)


def select_baseline(info: InstanceInfo, ctx: FoldContext) -> Selection:
    zone = ctx.settings.baseline_zone or ctx.options.x0_generators
    index = baseline_candidates(ctx.bank, info.intersection, info.p0, zone)
    return Selection(index) if len(index) else _nothing(info, ctx)


def select_labeling(info: InstanceInfo, ctx: FoldContext) -> Selection:
    if info.label == UNAVAILABLE:
        return Selection.none("unavailable")
    index = labeling_candidates(
        ctx.bank,
        info.intersection,
        info.p0,
        info.label,
        info.heading,
        zone_generators=ctx.settings.labeling_zone,
        tolerance=ctx.settings.heading_tolerance,
    )
    return Selection(index) if len(index) else _nothing(info, ctx)


def select_all_history(info: InstanceInfo, ctx: FoldContext) -> Selection:
    index = ctx.bank.of_intersection(info.intersection)
    return Selection(index) if len(index) else _nothing(info, ctx)


def methods(
    resources: ClusterResources | None = None, context: ContextResources | None = None
) -> dict[str, Method]:
    """Every method of ``settings.METHOD_NAMES``. Without ``resources``, the cluster methods fit
    the raw space on each fold's bank with the paper's cluster settings (no transformer space);
    without ``context``, ``context_clusters`` has its default settings and no context table
    (every context unknown: the plain transformer_clusters)."""
    resources = resources or ClusterResources()
    return {
        "baseline": Method(select_baseline),
        LABELING: Method(select_labeling),
        "all_history": Method(select_all_history),
        **cluster_methods(resources),
        **context_methods(context or context_resources(resources, None, None)),
    }
