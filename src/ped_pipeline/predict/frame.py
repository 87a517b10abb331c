"""A frame: every pedestrian visible at one time, predicted in one call (docs/predict.md, "Frames").

A frame is a table of rows grouped by pedestrian with a time column (``pedestrian``, ``t`` in s,
``x``, ``y``; optional ``vx vy ax ay`` samples at dt, ``intersection``): each pedestrian is
predicted from its last observed window (the run's W samples, :mod:`.observed`). A pedestrian
with less past than the window, or one not reached by ``deadline_ms``, is answered with the
calibrated physics box and flagged (``MethodPrediction.frame_flag``), never skipped.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np
import pandas as pd

from ped_pipeline.clustering import ClusterIndex
from ped_pipeline.clustering.index import Assignment
from ped_pipeline.reachability import ReachabilityOptions, ReachabilityResult
from ped_pipeline.reachability.data_driven import (
    PreparedHistory,
    prepare_history,
    reachable_sets_batch,
)
from ped_pipeline.selection.clusters import SPACE_OF, MethodState
from ped_pipeline.selection.context import FoldContext, InstanceInfo
from ped_pipeline.selection.engine import choose, deliver, delivered_sets
from ped_pipeline.selection.fallback import FALLBACK_PHYSICS, Outcome
from ped_pipeline.selection.settings import BOX_METHODS, LABELING, PHYSICS
from ped_pipeline.selection.unions import UnionResult
from ped_pipeline.trajectories import FEATURES, IngestSettings

from .observed import (
    RAW_COLUMNS,
    SIGNAL_COLUMNS,
    Observed,
    PredictInputError,
    _finite,
    _increasing,
    check_sample_times,
    from_raw,
    live_signal,
    observed_features,
    samples_on_grid,
    window_of,
)
from .predictor import Calibration, Predictor
from .result import UNCALIBRATED, MethodPrediction

logger = logging.getLogger(__name__)

FRAME_COLUMNS = ("pedestrian", "t", "x", "y")
SHORT_PAST = "short_past"  # less past than the observed window
DEADLINE = "deadline"  # not reached by deadline_ms
# With a deadline, pedestrians are predicted in groups of this many, the clock read between them.
DEADLINE_GROUP = 8
# The predictor's cache of prepared histories holds at most this many bytes (least recently used
# out first): ~190 bytes per transition column (the chunks, D, X₊; Pᵀ and its sorted support in
# the absolute frame), so 256 MiB hold about 1.4 million columns, ~90 clusters of 15,000.
CACHE_BYTES = 256 * 2**20


@dataclass(frozen=True)
class FramePedestrian:
    """One pedestrian of a frame: its observed window (``complete``), or, with less past, the rows
    it has (``past`` (n, 6), n < W: p₀, v₀ and heading of its physics box)."""

    observed: Observed
    complete: bool


def frame_pedestrians(
    frame: pd.DataFrame, intersection: str | None = None, settings: IngestSettings | None = None
) -> list[FramePedestrian]:
    """The pedestrians of a frame table, in the order they first appear, each from its rows sorted
    by ``t``: samples at dt (``vx vy ax ay`` given, the last W used, checked as
    :func:`~.observed.from_samples` checks a table) or raw positions (``x y t`` only, resampled
    by :func:`~.observed.from_raw`). Every problem but a short past is a
    :class:`PredictInputError` naming the pedestrian. The table is read into arrays once;
    ``settings``: the run's ``ingest`` and window W at dt (:func:`~.observed.window_of`; its
    kinematics derive vx … ay, as :meth:`Predictor.predict`)."""
    table = frame if isinstance(frame, pd.DataFrame) else pd.DataFrame(frame)
    given = set(table.columns)  # a set: pandas' own membership test costs more than the frame
    missing = [c for c in FRAME_COLUMNS if c not in given]
    if missing:
        raise PredictInputError(
            f"frame: missing columns {', '.join(missing)}; a frame has {' '.join(FRAME_COLUMNS)} "
            f"(+ optional {' '.join(FEATURES[2:])}, intersection, {' '.join(SIGNAL_COLUMNS)})"
        )
    if table.empty:
        return []
    samples = all(c in given for c in FEATURES)
    columns = FEATURES if samples else RAW_COLUMNS
    try:  # column by column: a frame is small, and selecting a sub-table costs more than this
        values = np.column_stack([table[c].to_numpy(dtype=np.float64) for c in columns])
        t = table["t"].to_numpy(dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise PredictInputError(
            f"frame: columns {', '.join(columns)}, t must be numbers ({error})"
        ) from error
    codes, distinct = _codes(table["pedestrian"].to_numpy().astype(str))
    names = distinct.tolist()
    where = _intersections(table, codes, names, intersection)
    order = np.lexsort((t, codes))  # by pedestrian (first appearance), then time
    bounds = np.searchsorted(codes[order], np.arange(len(names) + 1))
    lengths = np.diff(bounds)
    window, dt = window_of(settings)
    windows = samples & (lengths >= window)
    if windows.any():  # every full window's vx … ay in one call, each track from its row 0
        features = observed_features(
            values[order], settings, np.arange(len(order)) - np.repeat(bounds[:-1], lengths)
        )
    signals = _live_signals(table, order, bounds, names)
    out = []
    for i, name in enumerate(names):  # one Observed per pedestrian
        rows = order[bounds[i] : bounds[i + 1]]
        who = f"pedestrian {name}"
        if windows[i]:
            _finite(values[rows], FEATURES, who)
            check_sample_times(t[rows], who, settings)
            past = features[bounds[i + 1] - window : bounds[i + 1]].copy()
            out.append(FramePedestrian(Observed(name, past, where[i]), True))
        elif not samples and _window_filled(t[rows], window, dt):
            x, y = values[rows, 0], values[rows, 1]
            out.append(
                FramePedestrian(from_raw(x, y, t[rows], name, where[i], settings=settings), True)
            )
        else:
            past = _short_past(values[rows], t[rows], samples, who, settings)
            out.append(FramePedestrian(Observed(name, past, where[i]), False))
        if signals is not None:
            state, age = signals[i]
            out[-1] = replace(
                out[-1], observed=replace(out[-1].observed, signal_state=state, signal_age_s=age)
            )
    return out


def _live_signals(
    table: pd.DataFrame, order: np.ndarray, bounds: np.ndarray, names: Sequence[str]
) -> list[tuple[str, float]] | None:
    """Each pedestrian's live signal (state, age) from its last row (by ``t``) of the optional
    ``signal_state`` / ``signal_age_s`` columns (:func:`~.observed.live_signal`); None when the
    frame has neither."""
    given = [c for c in SIGNAL_COLUMNS if c in table.columns]
    if not given:
        return None
    last = order[bounds[1:] - 1]
    columns = {c: table[c].to_numpy(dtype=object)[last] for c in given}
    return [
        live_signal(
            *(columns[c][i] if c in columns else None for c in SIGNAL_COLUMNS),
            f"pedestrian {name}, last row",
        )
        for i, name in enumerate(names)
    ]


def _codes(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``pd.factorize`` of a small array in numpy (a fixed cost that matters for a frame of one
    pedestrian): each value's code and the distinct values, in the order they first appear."""
    distinct, first, inverse = np.unique(values, return_index=True, return_inverse=True)
    appearance = np.argsort(first)  # distinct values in the order they first appear
    rank = np.empty(len(first), dtype=np.int64)
    rank[appearance] = np.arange(len(first))
    return rank[inverse.ravel()], distinct[appearance]


def _intersections(
    table: pd.DataFrame, codes: np.ndarray, names: list[str], default: str | None
) -> list[str | None]:
    """Each pedestrian's intersection (its one non-null value of the column, else ``default``)."""
    if "intersection" not in table.columns:
        return [default] * len(names)
    column = table["intersection"].to_numpy(dtype=object)
    known = ~pd.isna(column)
    found = np.full(len(column), -1, dtype=np.int64)
    places = np.zeros(0, dtype=object)
    if known.any():
        found[known], places = _codes(column[known].astype(str))
    pairs = np.unique(codes[known] * (len(places) + 1) + found[known])
    pedestrian, place = pairs // (len(places) + 1), pairs % (len(places) + 1)
    several = np.flatnonzero(np.bincount(pedestrian, minlength=len(names)) > 1)
    if len(several):
        p = several[0]
        given = sorted(str(places[i]) for i in place[pedestrian == p])
        raise PredictInputError(f"pedestrian {names[p]}: several intersections {given}; give one")
    out = [default] * len(names)
    for p, i in zip(pedestrian, place, strict=True):
        out[int(p)] = str(places[i])
    return out


def _window_filled(t: np.ndarray, window: int, dt: float) -> bool:
    """Whether raw positions span an observed window: ``window`` samples on the dt grid, as
    :func:`~.observed.from_raw` counts them (it refuses fewer)."""
    if len(t) < 2 or not np.isfinite(t).all():
        return len(t) >= window  # from_raw names the bad value
    return samples_on_grid(t, dt) >= window


def _short_past(
    values: np.ndarray, t: np.ndarray, samples: bool, who: str, settings: IngestSettings | None
) -> np.ndarray:
    """(n, 6) x y vx vy ax ay of a pedestrian with less past than the window: its samples with
    vx … ay as the run's ingest derives them (``settings``), or for raw positions (off the dt
    grid) the backward differences as velocity (0 with one row), no acceleration."""
    _finite(values, FEATURES if samples else RAW_COLUMNS, who)
    _finite(t[:, None], ("t",), who)
    _increasing(t, who)
    if samples:  # vx … ay derived as for a full window (the run's kinematics)
        return observed_features(values, settings)
    xy = values[:, :2]
    velocity = np.zeros_like(xy)
    if len(xy) > 1:
        velocity[1:] = np.diff(xy, axis=0) / np.diff(t)[:, None]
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
    pedestrians = frame_pedestrians(frame, intersection, predictor.ingest)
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
        done = predict_windows(predictor, batch, names, level)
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
        lambdas, calibration = {}, Calibration(None, None, UNCALIBRATED)
    outcome = Outcome(f"{FALLBACK_PHYSICS}:{flag}", flag, None, 0, 0, 0)
    return [
        predictor._answer_of(
            observed,
            info,
            name,
            outcome,
            sets,
            ((), None),
            lambdas,
            calibration,
            frame_flag=flag,
            calibrated_as=PHYSICS,
        )
        for name in names
    ]


class HistoryCache:
    """Prepared histories (:class:`~ped_pipeline.reachability.data_driven.PreparedHistory`: what
    the sets of every pedestrian from one history share) by content, least recently used out
    first under ``max_bytes``. Safe under concurrent requests: the table is read and changed
    under a lock; entries are immutable and built outside it (two threads may build the same one;
    the last stored wins). A hit is checked against the stored chunks in full, so the key (shape,
    options and a sample of the values) only finds candidates."""

    def __init__(self, max_bytes: int = CACHE_BYTES) -> None:
        self.max_bytes = int(max_bytes)
        self.bytes = 0
        self.hits = self.misses = 0
        self._lock = threading.Lock()
        self._table: OrderedDict[tuple, tuple[np.ndarray, PreparedHistory]] = OrderedDict()

    def prepared(
        self, history: np.ndarray, steps: int, options: ReachabilityOptions
    ) -> PreparedHistory:
        """``prepare_history(history, steps, options)``, from the cache when it holds it."""
        sample = history[:: max(1, len(history) // 8), ::7].tobytes()
        key = (history.shape, steps, options, hash(sample))
        with self._lock:
            entry = self._table.get(key)
            if entry is not None:
                self._table.move_to_end(key)
        if entry is not None and np.array_equal(entry[0], history):
            self.hits += 1
            return entry[1]
        self.misses += 1
        prepared = prepare_history(history, steps, options)
        chunks = np.array(history, dtype=np.float64)
        chunks.flags.writeable = False
        size = chunks.nbytes + prepared.nbytes
        if size > self.max_bytes:
            return prepared
        with self._lock:
            old = self._table.pop(key, None)
            self.bytes += size - (0 if old is None else old[0].nbytes + old[1].nbytes)
            self._table[key] = (chunks, prepared)
            while self.bytes > self.max_bytes:
                _, (c, p) = self._table.popitem(last=False)
                self.bytes -= c.nbytes + p.nbytes
        return prepared


def history_cache(predictor: Predictor) -> HistoryCache:
    """The predictor's cache of prepared histories (made on first use; one per predictor)."""
    cache = predictor.__dict__.get("_history_cache")
    if cache is None:  # dict.setdefault is atomic: concurrent first requests get one cache
        cache = predictor.__dict__.setdefault("_history_cache", HistoryCache())
    return cache


class _Pending:
    """What the deferred core answers the chain: sets to come (taken as finite, so the chain
    stops at this history, as it does when the sets are finite)."""

    finite = True


_PENDING = _Pending()


class _DeferredCore:
    """A reachability core (``selection.prediction.Core``) that records each request (prepared
    history, p₀) and answers :data:`_PENDING`; :meth:`run` computes them all at once."""

    def __init__(self, cache: HistoryCache, steps: int, options: ReachabilityOptions) -> None:
        self.cache, self.steps, self.options = cache, steps, options
        self.histories: list[PreparedHistory] = []
        self.p0: list[np.ndarray] = []

    def core(self, cached: bool):
        def deferred(history: np.ndarray, p0: np.ndarray) -> _Pending:
            # a bad history raises here as reachable_sets would (the chain falls back on it)
            if cached:
                prepared = self.cache.prepared(history, self.steps, self.options)
            else:
                prepared = prepare_history(history, self.steps, self.options)
            self.histories.append(prepared)
            self.p0.append(np.asarray(p0, dtype=np.float64))
            return _PENDING

        return deferred

    def run(self) -> list[ReachabilityResult] | None:
        """The sets of every request (None: the batch failed; each is then computed alone)."""
        if not self.histories:
            return []
        try:
            return reachable_sets_batch(self.histories, np.stack(self.p0), self.steps, self.options)
        except (np.linalg.LinAlgError, FloatingPointError, OverflowError, ValueError):
            return None


def _cached(ctx: FoldContext, name: str) -> bool:
    """Whether a method's histories are shared between pedestrians (worth caching): not with the
    input anchored on each pedestrian's v₀, nor with chunks rotated to each one's heading."""
    if ctx.settings.input_anchor == "pedestrian":
        return False
    state = ctx.state.get(name)
    return not (isinstance(state, MethodState) and state.settings.rotation == "heading")


class _BatchedIndex:
    """A cluster index that answers the frame's query vectors from one batched query of all of
    them (:meth:`ClusterIndex.assign`), and any other query from the index itself; everything
    else is the index's."""

    def __init__(self, index: ClusterIndex, vectors: np.ndarray) -> None:
        self._index = index
        self._batch = index.assign(vectors)
        self._rows = {v.tobytes(): i for i, v in enumerate(vectors)}

    def assign(self, vectors: np.ndarray, k: int | None = None) -> Assignment:
        v = np.asarray(vectors, dtype=np.float64)
        row = self._rows.get(v[0].tobytes()) if k is None and v.shape[:1] == (1,) else None
        if row is None:
            return self._index.assign(vectors, k)
        return Assignment(
            **{f.name: getattr(self._batch, f.name)[row : row + 1] for f in fields(Assignment)}
        )

    def __len__(self) -> int:
        return len(self._index)

    def __getattr__(self, name: str):
        return getattr(self._index, name)


def _with_batched_index(
    ctx: FoldContext, infos: Sequence[InstanceInfo], names: Sequence[str]
) -> FoldContext:
    """The context with each asked cluster method's index answering the frame's queries from one
    batched query (the selection and the reported distance read the same rows: one index query
    per pedestrian instead of three, a frame of one included)."""
    state = dict(ctx.state)
    for name in names:
        method = state.get(name)
        if name not in SPACE_OF or not isinstance(method, MethodState):
            continue
        space = method.space
        if space.reason is not None or space.index is None or not infos:
            continue
        vectors = [v for v in (space.query(info) for info in infos) if v is not None]
        if vectors:
            index = _BatchedIndex(space.index, np.asarray(vectors, dtype=np.float64))
            state[name] = replace(method, space=replace(space, index=index))
    return replace(ctx, state=state)


def predict_windows(
    predictor: Predictor, batch: Sequence[Observed], names: Sequence[str], level: float | None
) -> list[MethodPrediction]:
    """:meth:`Predictor.predict` of complete windows, the batched way: one encoder forward for
    all (``_with_queries``), each method's selection and fallback chain per pedestrian with the
    reachability core deferred, then every requested set in one ``reachable_sets_batch`` from the
    predictor's cache of prepared histories. A pedestrian whose batched sets are not finite is
    decided by the one-at-a-time chain (it falls back as ``predict`` does)."""
    lambdas, calibration = predictor._lambdas(names, level)
    where = [predictor._intersection(o) for o in batch]
    bases = [predictor.base_method(name) for name in names]
    infos = predictor._infos(batch, where, labelled=LABELING in bases)
    ctx = _with_batched_index(predictor._with_queries(infos, bases), infos, bases)
    steps, options = predictor.steps, ctx.options
    deferred = _DeferredCore(history_cache(predictor), steps, options)
    outcomes: dict[tuple[int, str], Outcome] = {}
    waiting = []
    for name in dict.fromkeys(bases):  # each base method computed once
        if name in BOX_METHODS:  # no history: answered by the predictor's own sets below
            continue
        select, core = predictor.table[name].select, deferred.core(_cached(ctx, name))
        for i, info in enumerate(infos):
            outcome = choose(info, ctx, select, steps, core=core)
            outcomes[i, name] = outcome
            # the chain's last requests are its sets: one, or a union's parts, in order
            parts = len(outcome.result.parts) if isinstance(outcome.result, UnionResult) else 1
            if outcome.result is _PENDING or parts > 1:
                made = len(deferred.histories)
                waiting.append((i, name, range(made - parts, made)))
    results = deferred.run()
    for i, name, requests in waiting:
        found = [None] * len(requests) if results is None else [results[r] for r in requests]
        if all(r is not None and r.finite for r in found):
            result = found[0] if len(found) == 1 else UnionResult(tuple(found))
            outcomes[i, name] = replace(outcomes[i, name], result=result)
        else:
            outcomes[i, name] = choose(infos[i], ctx, predictor.table[name].select, steps)
    difficulty = predictor._difficulties(infos, names)
    out = []
    for i, (info, obs) in enumerate(zip(infos, batch, strict=True)):
        for name in names:
            base = predictor.base_method(name)
            out.append(
                _answer(
                    predictor,
                    ctx,
                    info,
                    obs,
                    name,
                    outcomes.get((i, base)),
                    lambdas,
                    calibration,
                    None if difficulty is None or base == name else difficulty[i],
                )
            )
    return out


def _answer(  # noqa: PLR0913, PLR0917 (the parts of one answer)
    predictor: Predictor,
    ctx: FoldContext,
    info: InstanceInfo,
    obs: Observed,
    name: str,
    outcome: Outcome | None,
    lambdas: dict[str, np.ndarray],
    calibration: Calibration,
    difficulty: np.ndarray | None = None,
) -> MethodPrediction:
    """One pedestrian's answer by one method from its batched outcome (of its base method, for
    ``<method>_adaptive`` scaled by λ_k × ``difficulty``), built as :meth:`Predictor.predict`
    builds it (``Predictor._answer_of``)."""
    base = predictor.base_method(name)
    if outcome is None:  # a box method asked for (physics, learned_centre)
        outcome, sets = predictor._deliver(info, base, ctx)
    elif outcome.result is None:  # fallen to the physics bound
        _, sets = deliver(info, ctx, None, predictor.steps, predictor.a_max)
    else:
        sets = delivered_sets(outcome.result)
    return predictor._answer_of(
        obs,
        info,
        name,
        outcome,
        sets,
        predictor._assignment(base, info, ctx),
        lambdas,
        calibration,
        difficulty=difficulty,
    )
