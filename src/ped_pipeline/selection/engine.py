"""The engine: every selection method on every evaluated instance, cross-validation by track, and
the summary.

:func:`run_methods` takes a method table ``name → Method(select, prepare)`` (``methods.methods``):
``select(info, ctx)`` returns a :class:`~ped_pipeline.selection.fallback.Selection` (positions in
the fold's history bank, or a reason for none); ``prepare(ctx)`` (optional) fits per-fold state
once, stored in ``ctx.state[name]``. ``physics`` is the engine's own (the physics bound, no
history).

Per fold, everything fitted on data is fitted without the fold's test tracks: the history bank,
the physics ``a_max: auto`` calibration and every method's ``prepare``.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Iterable, Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

import numpy as np
import pandas as pd

from ped_pipeline.errors import UserError
from ped_pipeline.progress import progress
from ped_pipeline.reachability import (
    ReachabilityOptions,
    ReachabilityResult,
    Zonotope,
    reachable_sets,
)
from ped_pipeline.reachability.zonotope import GAUGE_INSIDE_TOL
from ped_pipeline.trajectories import base_track_ids

from .context import FoldContext, InstanceInfo, Method, Selector
from .fallback import OK, Outcome, run_chain
from .history import HistoryBank, anchor_on_pedestrian, heading
from .instances import assign_folds, instance_arrays
from .oracle import UNAVAILABLE
from .physics import calibrate_a_max, causal_velocity, physics_gauge, physics_generators
from .settings import LABELING, PHYSICS, SelectionSettings

logger = logging.getLogger(__name__)


# ---------------------------------------------------------------------------------- one prediction
def set_metrics(
    result: ReachabilityResult, truth: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Area (S,), inclusion (S,) and gauge (S,) of R_1 … R_S against the truth k = 1 … S steps
    after p₀; inclusion is gauge ≤ 1 (up to the round-off slack of ``contains``)."""
    gauge, area = result.gauges(truth)
    return area, gauge <= 1.0 + GAUGE_INSIDE_TOL, gauge


def choose(info: InstanceInfo, ctx: FoldContext, select: Selector, steps: int) -> Outcome:
    """A method's outcome for one pedestrian: its selection, then the fallback chain with the
    reachability core (R_0 … R_steps with the fold's options, from p₀). The one path of the
    evaluation (:func:`predict`) and of the predictor (:func:`deliver`)."""
    selection = select(info, ctx)

    def reach(history: np.ndarray) -> ReachabilityResult:
        if ctx.settings.input_anchor == "pedestrian":  # after rotation (run_chain)
            v0 = info.v0 if info.v0_sets is None else info.v0_sets
            history = anchor_on_pedestrian(
                history, v0, input_definition=ctx.options.input_definition, dt=ctx.options.dt
            )
        return reachable_sets(history, info.p0, steps=steps, options=ctx.options)

    return run_chain(
        selection,
        ctx.bank,
        info.intersection,
        ctx.settings.history,
        reach,
        own_intersection_only=ctx.options.frame == "absolute",
    )


def deliver(
    info: InstanceInfo, ctx: FoldContext, select: Selector | None, steps: int, a_max: float
) -> tuple[Outcome, list[Zonotope]]:
    """A pedestrian's sets R_0 … R_steps without a truth: :func:`choose`, and the physics bound's
    sets (``a_max``) where the chain ends there; ``select`` None is the physics bound itself."""
    if select is None:
        return Outcome(OK, None, None, 0, 0, 0), physics_sets(
            info, a_max, steps, ctx.options, ctx.settings
        )
    outcome = choose(info, ctx, select, steps)
    if outcome.result is not None:
        return outcome, list(outcome.result.sets)
    return outcome, physics_sets(info, a_max, steps, ctx.options, ctx.settings)


def predict(
    info: InstanceInfo,
    method: str,
    ctx: FoldContext,
    truth: np.ndarray,
    physics: tuple[np.ndarray, np.ndarray, np.ndarray, list[Zonotope] | None],
    *,
    select: Selector,
) -> dict:
    """One row of ``reachable_sets``: a method's prediction for one instance, with fallbacks.

    ``physics``: (area (S,), inclusion (S,), gauge (S,), R₀ … R_S or None) of the physics bound
    for this instance, used when the chain ends there. With sets given (``keep_sets``), the row's ``sets``
    holds the zonotopes R₀ … R_S the method delivered.
    """
    start = time.perf_counter()
    outcome = choose(info, ctx, select, len(truth))
    if outcome.result is not None:
        area, inside, gauge = set_metrics(outcome.result, truth)
        t_cols, w_share = outcome.result.T, outcome.result.residual_share
        sets = outcome.result.sets if physics[3] is not None else None
    else:
        area, inside, gauge, sets = physics
        t_cols, w_share = 0, math.nan
    row = _row(
        info,
        method,
        status=outcome.status,
        reason=outcome.reason,
        k_selected=outcome.k_selected,
        k_used=outcome.k_used,
        dropped=outcome.dropped,
        t_cols=t_cols,
        w_share=w_share,
        area=area,
        inside=inside,
        gauge=gauge,
        seconds=time.perf_counter() - start,
    )
    return row if sets is None else {**row, "sets": list(sets)}


def _row(
    info: InstanceInfo,
    method: str,
    *,
    status: str,
    reason: str | None,
    k_selected: int,
    k_used: int,
    dropped: int,
    t_cols: int,
    w_share: float,
    area: np.ndarray,
    inside: np.ndarray,
    gauge: np.ndarray,
    seconds: float,
    a_max: float = math.nan,
) -> dict:
    return {
        "instance_id": info.instance_id,
        "chunk_id": info.chunk_id,
        "track_id": info.track_id,
        "intersection": info.intersection,
        "fold": info.fold,
        "method": method,
        "status": status,
        "fallback_reason": reason,
        "label": info.label,
        "k_selected": int(k_selected),
        "k_chunks": int(k_used),
        "dropped_no_continuation": int(dropped),
        "T": int(t_cols),
        "w_share": float(w_share),
        "final_area": float(area[-1]),
        "included_final": bool(inside[-1]),
        "area_per_step": [float(a) for a in area],
        "inclusion_per_step": [bool(b) for b in inside],
        "gauge_per_step": [float(g) for g in gauge],
        "time_s": float(seconds),
        "a_max": float(a_max),
    }


# ---------------------------------------------------------------------------------- worker pool
# The one module-level state of the package: what a pool worker's initializer receives (the fold's
# context and selectors), set once per worker process (and in-process for n_jobs = 1) and read by
# every batch that worker runs. Nothing outside :func:`run_methods` reads it.
_WORKER: dict[str, Any] = {}


def _init_worker(ctx: FoldContext, selectors: dict[str, Selector]) -> None:
    _WORKER["ctx"], _WORKER["selectors"] = ctx, selectors


def _work(batch: list[tuple[InstanceInfo, np.ndarray, tuple]]) -> list[dict]:
    ctx, selectors = _WORKER["ctx"], _WORKER["selectors"]
    return [
        predict(info, name, ctx, truth, phys, select=select)
        for info, truth, phys in batch
        for name, select in selectors.items()
    ]


def _ray_work(shared: list, batch: list[tuple[InstanceInfo, np.ndarray, tuple]]) -> list[dict]:
    """A Ray task's batch (``reachability.backend: ray``): the fold's context and selectors come
    from the object store, fetched once per worker and fold (``parallel.ray_map``)."""
    import ray

    (reference,) = shared
    if _WORKER.get("reference") != reference.hex():
        _init_worker(*ray.get(reference))
        _WORKER["reference"] = reference.hex()
    return _work(batch)


def _batches(items: list, size: int) -> list[list]:
    return [items[i : i + size] for i in range(0, len(items), size)]


# ---------------------------------------------------------------------------------- the evaluation
def plan_folds(
    instances: pd.DataFrame, track_split: pd.DataFrame, settings: SelectionSettings
) -> tuple[pd.DataFrame, dict[int, tuple[set, set]]]:
    """Which instances are evaluated in which fold, and each fold's history and calibration tracks.

    Without CV: the instances of test tracks, one fold 0; history = train + validation tracks;
    calibration (``a_max: auto``) = validation tracks. With ``cv_folds`` = F: the tracks of the
    evaluated intersections are dealt into F folds by track; fold f's history = every other track
    of that pool plus the train/validation tracks elsewhere; calibration = its validation tracks.
    With ``cv_by: intersection`` the folds are the evaluated intersections instead (fold i: the
    i-th in sorted order): fold i's history = every track of the pool outside that intersection
    plus the train/validation tracks elsewhere, so no instance has its own intersection in its
    history; F is not used then.

    Returns (instances with a ``fold`` column, only the evaluated ones; {fold: (history tracks,
    calibration tracks)}).
    """
    split = track_split.set_index("track_id")["split"]
    pool = track_split
    if settings.intersections is not None:
        pool = pool[pool["intersection"].isin(settings.intersections)]
    non_test = set(split.index[split.isin(["train", "validation"])])
    validation = set(split.index[split == "validation"])
    if settings.cv_folds is None:
        test = set(pool["track_id"][pool["split"] == "test"])
        folds = pd.Series(0, index=sorted(test), dtype=np.int64)
        plan = {0: (non_test, validation)}
    elif settings.cv_by == "intersection":
        names = sorted(pool["intersection"].unique())
        if len(names) < 2:
            raise UserError(
                f"reachability.cv_by=intersection needs at least 2 evaluated intersections, got "
                f"{names}: set reachability.intersections to two or more (or cv_by: track)"
            )
        folds = pd.Series(
            pool["intersection"].map({name: i for i, name in enumerate(names)}).to_numpy(),
            index=pool["track_id"].to_numpy(),
            dtype=np.int64,
        )
        pool_ids = set(pool["track_id"])
        plan = {}
        for f, name in enumerate(names):
            history = (pool_ids | non_test) - set(pool["track_id"][pool["intersection"] == name])
            plan[f] = (history, validation & history)
        logger.info("cross-validation by intersection: folds %s", dict(enumerate(names)))
    else:
        n_tracks = len(set(base_track_ids(pool["track_id"])))  # folds are dealt by pedestrian
        if int(settings.cv_folds) > n_tracks:
            raise UserError(
                f"reachability.cv_folds={settings.cv_folds} exceeds the {n_tracks} tracks of the "
                f"evaluated intersections: set reachability.cv_folds to at most {n_tracks} "
                "(or null for the test split only)"
            )
        folds = assign_folds(pool["track_id"], int(settings.cv_folds), settings.seed)
        pool_ids = set(pool["track_id"])
        plan = {}
        for f in range(int(settings.cv_folds)):
            out = set(folds.index[folds == f])
            history = (pool_ids | non_test) - out
            plan[f] = (history, (validation & history))
    evaluated = instances[instances["track_id"].isin(folds.index)].copy()
    evaluated["fold"] = folds.reindex(evaluated["track_id"]).to_numpy().astype(np.int64)
    return evaluated.reset_index(drop=True), plan


def calibration_plan(
    instances: pd.DataFrame, track_split: pd.DataFrame, settings: SelectionSettings
) -> tuple[pd.DataFrame, dict[int, tuple[set, set]]]:
    """Without CV, the instances of split conformal calibration (docs/calibration.md): the
    validation tracks' (the calibration set) and the test tracks' (the calibrated set) of the
    evaluated intersections, one fold 0 whose history is the **train tracks only** (and whose
    ``a_max: auto`` calibrates on them), so both sets come from one procedure.

    A track is the base pedestrian with all its ``~n`` parts (``base_track_ids``; data_processing's
    split keeps a pedestrian's parts together, a split made otherwise may not): a train part of a
    calibration or test pedestrian leaves the history, and the validation parts of a pedestrian with test parts are
    not calibration instances (calibration and calibrated instances never share a track); both
    counts are logged. Returns what :func:`plan_folds` returns.
    """
    pool = track_split
    if settings.intersections is not None:
        pool = pool[pool["intersection"].isin(settings.intersections)]
    test = set(pool["track_id"][pool["split"] == "test"])
    test_bases = list(set(base_track_ids(test)))
    candidates = pool["track_id"][pool["split"] == "validation"].to_numpy(dtype=object)
    validation = set(candidates[~np.isin(base_track_ids(candidates), test_bases)])
    evaluated_bases = list(set(test_bases) | set(base_track_ids(validation)))
    train = track_split["track_id"][track_split["split"] == "train"].to_numpy(dtype=object)
    history = set(train[~np.isin(base_track_ids(train), evaluated_bases)])
    logger.info(
        "calibration plan: %d validation tracks calibrate (%d left out: a part of a test "
        "pedestrian), %d test tracks calibrated, history %d train tracks (%d left out: a part of "
        "an evaluated pedestrian)",
        len(validation),
        len(candidates) - len(validation),
        len(test),
        len(history),
        len(train) - len(history),
    )
    folds = pd.Series(0, index=sorted(test | validation), dtype=np.int64)
    evaluated = instances[instances["track_id"].isin(folds.index)].copy()
    evaluated["fold"] = folds.reindex(evaluated["track_id"]).to_numpy().astype(np.int64)
    return evaluated.reset_index(drop=True), {0: (history, history)}


def sets_velocity(
    instances: pd.DataFrame,
    chunk_values: Mapping[str, np.ndarray],
    settings: SelectionSettings,
    dt: float,
) -> np.ndarray:
    """v₀ (N, 2) of the physics bound and the input anchor (``reachability.v0``): the instances'
    measured velocity, or the causal backward difference over ``v0_rows`` observed rows."""
    _, v0, _ = instance_arrays(instances)
    if settings.v0 == "measured" or len(instances) == 0:
        return v0
    past = np.stack([chunk_values[c][:, :2] for c in instances["chunk_id"]])
    return causal_velocity(past, settings.v0_rows, dt)


def _infos(
    instances: pd.DataFrame,
    chunk_values: Mapping[str, np.ndarray],
    labels: Mapping[str, str],
    v0_sets: np.ndarray,
) -> list[InstanceInfo]:
    p0, v0, _ = instance_arrays(instances)
    out = []
    for i, row in enumerate(instances.itertuples(index=False)):
        past = chunk_values[row.chunk_id]
        out.append(
            InstanceInfo(
                index=i,
                instance_id=row.instance_id,
                chunk_id=row.chunk_id,
                intersection=row.intersection,
                track_id=row.track_id,
                fold=int(row.fold),
                p0=p0[i],
                v0=v0[i],
                past=past,
                label=labels.get(row.chunk_id, UNAVAILABLE),
                heading=float(heading(past)),
                v0_sets=v0_sets[i],
            )
        )
    return out


def table_for(settings: SelectionSettings, methods: Mapping[str, Method]) -> dict[str, Method]:
    """The entries of ``methods`` that ``settings.methods`` names, in that order (physics aside)."""
    missing = [m for m in settings.selectors if m not in methods]
    if missing:
        raise ValueError(f"methods {missing} are not in the method table {sorted(methods)}")
    return {m: methods[m] for m in settings.selectors}


def prepare_fold(ctx: FoldContext, table: Mapping[str, Method]) -> FoldContext:
    """Run every method's ``prepare`` once for the fold (its state in ``ctx.state``)."""
    for name, method in table.items():
        if method.prepare is not None:
            ctx.state[name] = method.prepare(ctx)
    return ctx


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
    """Every evaluated instance × method: one row each (see :func:`_row` for the columns).

    ``instances``: :func:`~ped_pipeline.selection.instances.build_instances` of all tracks (test
    and calibration instances are taken from it). ``chunk_labels``: chunk_id, label (oracle).
    ``methods``: the method table (``methods.methods(resources)``); it must hold every method of
    ``settings.methods`` but physics. ``instance_ids``: only these evaluated instances (same fold
    plan, banks and calibration as the full run; an id the plan does not evaluate is an error).
    ``keep_sets``: add a column ``sets`` with each row's zonotopes R₀ … R_S (the physics bound's
    where the chain ends there), to draw them. ``calibration``: the instances and history of
    :func:`calibration_plan` (no CV: validation and test tracks, train-only history) instead of
    :func:`plan_folds`'s.
    """
    settings.validate()
    table = table_for(settings, methods)
    evaluated, plan = (calibration_plan if calibration else plan_folds)(
        instances, track_split, settings
    )
    if instance_ids is not None:
        wanted = list(dict.fromkeys(instance_ids))
        missing = set(wanted) - set(evaluated["instance_id"])
        if missing:
            raise ValueError(f"not evaluated in this plan: {sorted(missing)[:3]}")
        evaluated = evaluated[evaluated["instance_id"].isin(wanted)].reset_index(drop=True)
    labels = (
        {}
        if chunk_labels is None
        else dict(zip(chunk_labels["chunk_id"], chunk_labels["label"], strict=True))
    )
    label_series = None if chunk_labels is None else chunk_labels.set_index("chunk_id")["label"]
    needed = chunks[chunks["chunk_id"].isin(evaluated["chunk_id"])].sort_values(
        ["track_id", "chunk_index", "step"], kind="stable"
    )
    length = int(chunks["step"].max()) + 1 if len(chunks) else 50
    values = (
        needed[["x", "y", "vx", "vy", "ax", "ay"]].to_numpy(dtype=np.float64).reshape(-1, length, 6)
    )
    chunk_values = dict(zip(needed["chunk_id"].to_numpy()[::length], values, strict=True))
    v0_all = sets_velocity(evaluated, chunk_values, settings, options.dt)
    infos = _infos(evaluated, chunk_values, labels, v0_all)
    p0_all, _, truth = instance_arrays(evaluated)
    headings = np.array([info.heading for info in infos])
    x0 = np.asarray(options.x0_generators)
    _log_unavailable(evaluated, labels, table)

    rows: list[dict] = []
    bar = progress(
        total=len(evaluated), desc="reachable sets", unit="instance", enabled=settings.progress
    )
    for fold, (history_tracks, calibration_tracks) in plan.items():
        at = np.flatnonzero(evaluated["fold"].to_numpy() == fold)
        if len(at) == 0:
            continue
        a_max = resolve_a_max(settings, instances, calibration_tracks, options)
        gauge, area = physics_gauge(
            p0_all[at],
            v0_all[at],
            truth[at],
            a_max,
            dt=options.dt,
            x0_generators=x0,
            frame=settings.physics_frame,
            heading=headings[at],
        )
        area = np.broadcast_to(area, gauge.shape)  # (S,) on the world axes, (N, S) by heading
        inside = gauge <= 1.0 + GAUGE_INSIDE_TOL
        bounds = [
            physics_sets(infos[i], a_max, truth.shape[1], options, settings) if keep_sets else None
            for i in at
        ]
        if PHYSICS in settings.methods:
            rows += [
                _with_sets(
                    _row(
                        infos[i],
                        PHYSICS,
                        status=OK,
                        reason=None,
                        k_selected=0,
                        k_used=0,
                        dropped=0,
                        t_cols=0,
                        w_share=math.nan,
                        area=area[j],
                        inside=inside[j],
                        gauge=gauge[j],
                        seconds=0.0,
                        a_max=a_max,
                    ),
                    bounds[j],
                )
                for j, i in enumerate(at)
            ]
        if not table:
            bar.update(len(at))
            continue
        bank = HistoryBank.from_chunks(chunks, history_tracks, label_series)
        assert not set(bank.track_id) & set(evaluated["track_id"].to_numpy()[at]), (
            "test track in history"
        )
        if calibration:  # the plan keeps whole pedestrians (every ~n part) out of the history
            evaluated_bases = set(base_track_ids(evaluated["track_id"].to_numpy()[at]))
            assert not set(base_track_ids(bank.track_id)) & evaluated_bases, (
                "a calibration or test pedestrian in the history"
            )
        ctx = prepare_fold(
            FoldContext(fold=fold, bank=bank, settings=settings, options=options), table
        )
        selectors = {name: method.select for name, method in table.items()}
        tasks = [
            (infos[i], truth[i], (area[j], inside[j], gauge[j], bounds[j]))
            for j, i in enumerate(at)
        ]
        n_jobs = 1 if keep_sets else _n_jobs(settings.n_jobs)  # zonotopes stay in this process
        batches = _batches(tasks, max(1, len(tasks) // (4 * n_jobs)))
        if settings.backend == "ray" and not keep_sets:
            from ped_pipeline.parallel.ray_map import ray_map
            from ped_pipeline.parallel.runtime import ensure_ray

            what = "reachability.backend: ray"
            ensure_ray(what, num_cpus=n_jobs)  # a running Ray, RAY_ADDRESS's, or a local one
            for i, batch_rows in ray_map(what, _ray_work, (ctx, selectors), batches):
                rows += batch_rows
                bar.update(len(batches[i]))
        elif n_jobs <= 1 or len(tasks) < 2:
            _init_worker(ctx, selectors)
            for task in tasks:
                rows += _work([task])
                bar.update(1)
        else:
            with ProcessPoolExecutor(
                n_jobs, initializer=_init_worker, initargs=(ctx, selectors)
            ) as pool:
                futures = {pool.submit(_work, b): len(b) for b in batches}
                for future in as_completed(futures):
                    rows += future.result()
                    bar.update(futures[future])
    bar.close()
    return _ordered(pd.DataFrame(rows), evaluated, settings.methods)


def physics_sets(
    info: InstanceInfo,
    a_max: float,
    steps: int,
    options: ReachabilityOptions,
    settings: SelectionSettings,
) -> list[Zonotope]:
    """The physics bound's zonotopes R₀ … R_S of one instance (drawn, and the predictor's), with the v₀ and
    frame of its gauges."""
    x0 = np.asarray(options.x0_generators, dtype=np.float64)
    turned = np.array([info.heading]) if settings.physics_frame == "heading" else None
    generators = physics_generators(
        steps, a_max, dt=options.dt, x0_generators=x0, heading=turned
    ).reshape(steps, 2, -1)
    v0 = info.v0 if info.v0_sets is None else info.v0_sets
    t = np.arange(1, steps + 1) * options.dt
    return [Zonotope(info.p0, x0)] + [
        Zonotope(info.p0 + v0 * tk, g) for tk, g in zip(t, generators, strict=True)
    ]


def _with_sets(row: dict, sets: list[Zonotope] | None) -> dict:
    return row if sets is None else {**row, "sets": sets}


def _n_jobs(n_jobs: int | None) -> int:
    if n_jobs is None or n_jobs == 0:
        return 1
    return max(1, (os.cpu_count() or 1) + 1 + n_jobs) if n_jobs < 0 else int(n_jobs)


def resolve_a_max(
    settings: SelectionSettings,
    instances: pd.DataFrame,
    calibration_tracks: set,
    options: ReachabilityOptions,
) -> float:
    """The physics bound's a_max of a fold: ``physics.a_max``, or (``auto``) the smallest that
    reaches ``physics.target`` at the last step on the calibration tracks' instances."""
    if settings.a_max != "auto":
        return float(settings.a_max)
    cal = instances[instances["track_id"].isin(calibration_tracks)]
    p0, v0, truth = instance_arrays(cal)
    a = calibrate_a_max(
        p0,
        v0,
        truth[:, settings.steps - 1],
        settings.a_max_target,
        steps=settings.steps,
        dt=options.dt,
        x0_generators=np.asarray(options.x0_generators),
    )
    logger.info("physics a_max: auto → %.4f m/s² on %d calibration instances", a, len(cal))
    return a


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


def _ordered(rows: pd.DataFrame, evaluated: pd.DataFrame, methods: Iterable[str]) -> pd.DataFrame:
    if rows.empty:
        return rows
    order = {m: i for i, m in enumerate(methods)}
    position = dict(zip(evaluated["instance_id"], range(len(evaluated)), strict=True))
    rows = rows.assign(_i=rows["instance_id"].map(position), _m=rows["method"].map(order))
    return rows.sort_values(["_i", "_m"]).drop(columns=["_i", "_m"]).reset_index(drop=True)
