"""The fold protocol: which instances each fold evaluates, its history and calibration tracks, and
what is fitted per fold (the history bank, every method's ``prepare``) without its test tracks."""

from __future__ import annotations

import logging
from collections.abc import Mapping

import numpy as np
import pandas as pd

from ped_pipeline.errors import UserError
from ped_pipeline.trajectories import base_track_ids

from .context import FoldContext, Method
from .history import HistoryBank
from .instances import assign_folds
from .settings import SelectionSettings

logger = logging.getLogger(__name__)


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
    return _in_folds(instances, folds), plan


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
    return _in_folds(instances, folds), {0: (history, history)}


def _in_folds(instances: pd.DataFrame, folds: pd.Series) -> pd.DataFrame:
    """The instances of the tracks of ``folds`` (track_id → fold), with their ``fold`` column."""
    evaluated = instances[instances["track_id"].isin(folds.index)].copy()
    evaluated["fold"] = folds.reindex(evaluated["track_id"]).to_numpy().astype(np.int64)
    return evaluated.reset_index(drop=True)


def fold_bank(
    chunks: pd.DataFrame,
    history_tracks: set,
    labels: pd.Series | None,
    evaluated_tracks: np.ndarray,
    *,
    whole_pedestrians: bool,
) -> HistoryBank:
    """A fold's history bank, checked to hold none of the fold's evaluated tracks (with
    ``whole_pedestrians``, as :func:`calibration_plan` keeps them: no ``~n`` part of them)."""
    bank = HistoryBank.from_chunks(chunks, history_tracks, labels)
    assert not set(bank.track_id) & set(evaluated_tracks), "test track in history"
    if whole_pedestrians:
        assert not set(base_track_ids(bank.track_id)) & set(base_track_ids(evaluated_tracks)), (
            "a calibration or test pedestrian in the history"
        )
    return bank


def prepare_fold(ctx: FoldContext, table: Mapping[str, Method]) -> FoldContext:
    """Run every method's ``prepare`` once for the fold (its state in ``ctx.state``)."""
    for name, method in table.items():
        if method.prepare is not None:
            ctx.state[name] = method.prepare(ctx)
    return ctx
