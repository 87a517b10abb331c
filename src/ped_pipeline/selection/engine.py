"""The engine: every selection method on every evaluated instance, cross-validation by track, and
the summary.

:func:`run_methods` takes a method table ``name → Method(select, prepare)`` (``methods.methods``):
``select(info, ctx)`` returns a :class:`~ped_pipeline.selection.fallback.Selection` (positions in
the fold's history bank, or a reason for none); ``prepare(ctx)`` (optional) fits per-fold state
once, stored in ``ctx.state[name]``. ``physics`` (the physics bound, no history) and
``learned_centre`` (its box on a forecast fitted on the fold's bank, :mod:`.learned_centre`) are
the engine's own.

Per fold, everything fitted on data is fitted without the fold's test tracks: the history bank,
the physics ``a_max: auto`` calibration, the learned centre's forecast and every method's
``prepare``. The parts: the fold protocol (:mod:`.folds`), one prediction (:mod:`.prediction`),
the row schema (:mod:`.rows`), the physics bound (:mod:`.physics`) and the map over instances
(:mod:`ped_pipeline.parallel`).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping

import numpy as np
import pandas as pd

from ped_pipeline.parallel import map_instances, worker_count
from ped_pipeline.progress import progress
from ped_pipeline.reachability import ReachabilityOptions

from .context import FoldContext, Method, instance_infos
from .folds import calibration_plan, fold_bank, plan_folds, prepare_fold
from .instances import instance_arrays, observed_chunks
from .learned_centre import learned_bounds
from .oracle import UNAVAILABLE
from .physics import fold_bounds, physics_sets, resolve_a_max, sets_velocity
from .prediction import choose, deliver, delivered_sets, predict, predict_instance
from .rows import ordered_rows, physics_row, set_metrics
from .settings import LABELING, LEARNED_CENTRE, PHYSICS, SelectionSettings

# The engine's documented names, defined in its parts.
__all__ = [
    "calibration_plan",
    "choose",
    "deliver",
    "delivered_sets",
    "physics_sets",
    "plan_folds",
    "predict",
    "prepare_fold",
    "resolve_a_max",
    "run_methods",
    "set_metrics",
    "sets_velocity",
    "table_for",
]

logger = logging.getLogger(__name__)


def table_for(settings: SelectionSettings, methods: Mapping[str, Method]) -> dict[str, Method]:
    """The entries of ``methods`` that ``settings.methods`` names, in that order (physics aside)."""
    missing = [m for m in settings.selectors if m not in methods]
    if missing:
        raise ValueError(f"methods {missing} are not in the method table {sorted(methods)}")
    return {m: methods[m] for m in settings.selectors}


def run_methods(
    instances: pd.DataFrame,
    chunks: pd.DataFrame,
    track_split: pd.DataFrame,
    chunk_labels: pd.DataFrame | None,
    *,
    settings: SelectionSettings,
    options: ReachabilityOptions,
    methods: Mapping[str, Method],
    instance_ids: Iterable[str] | None = None,
    keep_sets: bool = False,
    calibration: bool = False,
) -> pd.DataFrame:
    """Every evaluated instance × method: one row each (see :func:`.rows.result_row` for the
    columns).

    ``instances``: :func:`~ped_pipeline.selection.instances.build_instances` of all tracks (test
    and calibration instances are taken from it). ``chunk_labels``: chunk_id, label (oracle).
    ``methods``: the method table (``methods.methods(resources)``); it must hold every method of
    ``settings.methods`` but physics. ``instance_ids``: only these evaluated instances (same fold
    plan, banks and calibration as the full run; an id the plan does not evaluate is an error).
    ``keep_sets``: add a column ``sets`` with each row's zonotopes R₀ … R_S (the physics bound's
    where the chain ends there), to draw them; they stay in this process. ``calibration``: the
    instances and history of :func:`calibration_plan` (no CV: validation and test tracks,
    train-only history) instead of :func:`plan_folds`'s.
    """
    settings.validate()
    table = table_for(settings, methods)
    plan_of = calibration_plan if calibration else plan_folds
    evaluated, plan = plan_of(instances, track_split, settings)
    if instance_ids is not None:
        evaluated = _only(evaluated, instance_ids)
    labels = (
        {}
        if chunk_labels is None
        else dict(zip(chunk_labels["chunk_id"], chunk_labels["label"], strict=True))
    )
    label_series = None if chunk_labels is None else chunk_labels.set_index("chunk_id")["label"]
    chunk_values = observed_chunks(chunks, evaluated["chunk_id"])
    v0_sets = sets_velocity(evaluated, chunk_values, settings, options.dt)
    infos = instance_infos(evaluated, chunk_values, labels, v0_sets)
    truth = instance_arrays(evaluated)[2]
    _log_unavailable(evaluated, labels, table)
    n_jobs = 1 if keep_sets else worker_count(settings.n_jobs)
    backend = "process" if keep_sets else settings.backend

    rows: list[dict] = []
    bar = progress(
        total=len(evaluated), desc="reachable sets", unit="instance", enabled=settings.progress
    )
    for fold, (history_tracks, calibration_tracks) in plan.items():
        at = np.flatnonzero(evaluated["fold"].to_numpy() == fold)
        if len(at) == 0:
            continue
        a_max = resolve_a_max(settings, instances, calibration_tracks, options)
        fold_infos = [infos[i] for i in at]
        bounds = fold_bounds(fold_infos, truth[at], a_max, options, settings, keep_sets=keep_sets)
        if PHYSICS in settings.methods:
            rows += [
                physics_row(info, PHYSICS, b, a_max)
                for info, b in zip(fold_infos, bounds, strict=True)
            ]
        learned = LEARNED_CENTRE in settings.methods
        if not table and not learned:
            bar.update(len(at))
            continue
        evaluated_tracks = evaluated["track_id"].to_numpy()[at]
        bank = fold_bank(
            chunks, history_tracks, label_series, evaluated_tracks, whole_pedestrians=calibration
        )
        if learned:
            centred = learned_bounds(
                fold_infos,
                truth[at],
                bank,
                a_max,
                options=options,
                settings=settings,
                keep_sets=keep_sets,
            )
            rows += [
                physics_row(info, LEARNED_CENTRE, b, a_max)
                for info, b in zip(fold_infos, centred, strict=True)
            ]
        if not table:
            bar.update(len(at))
            continue
        ctx = prepare_fold(
            FoldContext(fold=fold, bank=bank, settings=settings, options=options), table
        )
        selectors = {name: method.select for name, method in table.items()}
        tasks = list(zip(fold_infos, truth[at], bounds, strict=True))
        for done, batch_rows in map_instances(
            predict_instance, (ctx, selectors), tasks, n_jobs=n_jobs, backend=backend
        ):
            rows += batch_rows
            bar.update(done)
    bar.close()
    return ordered_rows(pd.DataFrame(rows), evaluated, settings.methods)


def _only(evaluated: pd.DataFrame, instance_ids: Iterable[str]) -> pd.DataFrame:
    wanted = list(dict.fromkeys(instance_ids))
    missing = set(wanted) - set(evaluated["instance_id"])
    if missing:
        raise ValueError(f"not evaluated in this plan: {sorted(missing)[:3]}")
    return evaluated[evaluated["instance_id"].isin(wanted)].reset_index(drop=True)


def _log_unavailable(
    evaluated: pd.DataFrame, labels: Mapping[str, str], methods: Iterable[str]
) -> None:
    if LABELING not in methods:
        return
    missing = evaluated[
        ~evaluated["chunk_id"].map(lambda c: labels.get(c, UNAVAILABLE) != UNAVAILABLE)
    ]
    for intersection, n in missing["intersection"].value_counts().items():
        logger.warning(
            "labeling unavailable at %s (no regions): %d instances fall back", intersection, n
        )
