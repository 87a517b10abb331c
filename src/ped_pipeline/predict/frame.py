"""A frame: every pedestrian visible at one time, predicted in one call (docs/predict.md, "Frames").

A frame is a table of rows grouped by pedestrian with a time column (``pedestrian``, ``t`` in s,
``x``, ``y``; optional ``vx vy ax ay`` samples at 10 Hz, ``intersection``): each pedestrian is
predicted from its last observed window (the last 50 samples, :mod:`.observed`). A pedestrian
with less past than the window, or one not reached by ``deadline_ms``, is answered with the
calibrated physics box and flagged (``MethodPrediction.frame_flag``), never skipped.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ped_pipeline.selection.engine import deliver
from ped_pipeline.selection.fallback import FALLBACK_PHYSICS
from ped_pipeline.selection.settings import PHYSICS
from ped_pipeline.trajectories import DT, FEATURES

from .observed import OBSERVED, RAW_COLUMNS, Observed, PredictInputError, from_raw, from_samples
from .predictor import Predictor, _scaled
from .result import UNCALIBRATED, MethodPrediction, StepSet

logger = logging.getLogger(__name__)

FRAME_COLUMNS = ("pedestrian", "t", "x", "y")
SHORT_PAST = "short_past"  # less past than the observed window
DEADLINE = "deadline"  # not reached by deadline_ms
# With a deadline, pedestrians are predicted in groups of this many, the clock read between them.
DEADLINE_GROUP = 8


@dataclass(frozen=True)
class FramePedestrian:
    """One pedestrian of a frame: its observed window (``complete``), or, with less past, the rows
    it has (``past`` (n, 6), n < 50: p₀, v₀ and heading of its physics box)."""

    observed: Observed
    complete: bool


def frame_pedestrians(
    frame: pd.DataFrame, intersection: str | None = None
) -> list[FramePedestrian]:
    """The pedestrians of a frame table, in the order they first appear, each from its rows sorted
    by ``t``: samples at 10 Hz (``vx vy ax ay`` given, the last 50 used) or raw positions (``x y
    t`` only, resampled by :func:`~.observed.from_raw`). Every problem but a short past is a
    :class:`PredictInputError` naming the pedestrian."""
    table = pd.DataFrame(frame)
    missing = [c for c in FRAME_COLUMNS if c not in table.columns]
    if missing:
        raise PredictInputError(
            f"frame: missing columns {', '.join(missing)}; a frame has {' '.join(FRAME_COLUMNS)} "
            f"(+ optional {' '.join(FEATURES[2:])}, intersection)"
        )
    if table.empty:
        return []
    samples = all(c in table.columns for c in FEATURES)
    out = []
    for pedestrian, unsorted in table.groupby(table["pedestrian"].astype(str), sort=False):
        rows = unsorted.sort_values("t", kind="stable")
        where = _intersection_of(rows, str(pedestrian), intersection)
        who = f"pedestrian {pedestrian}"
        if _window_filled(rows, samples):
            observed = (
                from_samples(rows, str(pedestrian), where)
                if samples
                else from_raw(rows["x"], rows["y"], rows["t"], str(pedestrian), where)
            )
            out.append(FramePedestrian(observed, True))
            continue
        past = _short_past(rows, samples, who)
        out.append(FramePedestrian(Observed(str(pedestrian), past, where), False))
    return out


def _intersection_of(rows: pd.DataFrame, pedestrian: str, default: str | None) -> str | None:
    if "intersection" not in rows.columns:
        return default
    names = rows["intersection"].dropna().astype(str).unique()
    if len(names) > 1:
        raise PredictInputError(
            f"pedestrian {pedestrian}: several intersections {sorted(names)}; give one"
        )
    return names[0] if len(names) else default


def _window_filled(rows: pd.DataFrame, samples: bool) -> bool:
    """Whether the rows hold an observed window: 50 samples, or raw positions spanning 49·dt
    (:func:`~.observed.from_raw` resamples them; it refuses fewer than 50 on the grid)."""
    if samples:
        return len(rows) >= OBSERVED
    t = pd.to_numeric(rows["t"], errors="coerce").to_numpy(dtype=np.float64)
    if len(t) < 2 or not np.isfinite(t).all():
        return len(t) >= OBSERVED  # from_raw names the bad value
    return int(np.floor((t[-1] - t[0]) / DT + 1e-9)) + 1 >= OBSERVED


def _short_past(rows: pd.DataFrame, samples: bool, who: str) -> np.ndarray:
    """(n, 6) x y vx vy ax ay of a pedestrian with less past than the window: its samples, or
    for raw positions the backward differences as velocity (0 with one row), no acceleration."""
    columns = FEATURES if samples else RAW_COLUMNS
    try:
        values = rows[list(columns)].to_numpy(dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise PredictInputError(f"{who}: columns {', '.join(columns)} must be numbers ({error})")
    if not np.isfinite(values).all():
        raise PredictInputError(f"{who}: NaN/inf values in {', '.join(columns)}; give finite ones")
    if samples:
        return values
    xy, t = values[:, :2], values[:, 2]
    velocity = np.zeros_like(xy)
    if len(xy) > 1:
        step = np.diff(t)[:, None]
        if (step <= 0).any():
            raise PredictInputError(f"{who}: time does not increase; give samples in time order")
        velocity[1:] = np.diff(xy, axis=0) / step
        velocity[0] = velocity[1]
    return np.hstack([xy, velocity, np.zeros_like(xy)])


def predict_frame(
    predictor: Predictor,
    frame: pd.DataFrame,
    intersection: str | None = None,
    methods: Sequence[str] | str | None = None,
    *,
    level: float | None = None,
    deadline_ms: float | None = None,
) -> list[MethodPrediction]:
    """The sets of every pedestrian of ``frame`` by each method (:meth:`Predictor.predict_frame`),
    pedestrian-major in the frame's order."""
    start = time.perf_counter()
    names = predictor._methods(methods)
    predictor._lambdas(names, level)  # a level the table lacks is refused before any work
    pedestrians = frame_pedestrians(frame, intersection)
    answers: dict[int, list[MethodPrediction]] = {}
    complete = [i for i, p in enumerate(pedestrians) if p.complete]
    group = len(complete) if deadline_ms is None else DEADLINE_GROUP
    late = []
    for first in range(0, len(complete), max(group, 1)):
        at = complete[first : first + group]
        if deadline_ms is not None and 1000 * (time.perf_counter() - start) > deadline_ms:
            late = complete[first:]
            break
        batch = [pedestrians[i].observed for i in at]
        done = predictor.predict(batch, methods=names, level=level)
        for j, i in enumerate(at):
            answers[i] = done[j * len(names) : (j + 1) * len(names)]
    for i, p in enumerate(pedestrians):
        if not p.complete:
            answers[i] = box_answers(predictor, p.observed, names, level, SHORT_PAST)
    for i in late:
        answers[i] = box_answers(predictor, pedestrians[i].observed, names, level, DEADLINE)
    if late:
        logger.warning(
            "frame: %d of %d pedestrians not reached in %g ms, answered with the physics box",
            len(late),
            len(pedestrians),
            deadline_ms,
        )
    return [a for i in range(len(pedestrians)) for a in answers[i]]


def box_answers(
    predictor: Predictor, observed: Observed, names: Sequence[str], level: float | None, flag: str
) -> list[MethodPrediction]:
    """Each method's answer for a pedestrian answered with the physics box (``flag``): the physics
    bound's sets from its p₀, v₀ (and heading), scaled by the physics λ at ``level`` where the
    run calibrated it."""
    where = predictor._intersection(observed)
    [info] = predictor._infos([observed], [where], labelled=False)
    _, sets = deliver(info, predictor.context, None, predictor.steps, predictor.a_max)
    try:
        lambdas, calibration = predictor._lambdas([PHYSICS], level)
    except PredictInputError:  # no physics λ at this level: the box as computed
        lambdas, calibration = {}, UNCALIBRATED
    scale = lambdas.get(PHYSICS)
    dt = predictor.context.options.dt
    steps = tuple(
        StepSet(k, k * dt, _scaled(z, scale, k))
        for k, z in enumerate(sets[1 : predictor.steps + 1], start=1)
    )
    return [
        MethodPrediction(
            pedestrian=observed.pedestrian,
            intersection=where,
            method=name,
            status=f"{FALLBACK_PHYSICS}:{flag}",
            fallback_reason=flag,
            clusters=(),
            distance=None,
            k=0,
            T=0,
            level=None if scale is None else float(level),
            calibration=calibration,
            sets=steps,
            frame_flag=flag,
        )
        for name in names
    ]
