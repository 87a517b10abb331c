"""One pedestrian's observed track, checked, as the predictor needs it (docs/predict.md).

Two inputs, each single or batched:

* **samples**: the last W samples at the run's dt with columns ``x y vx vy ax ay`` (a table, or
  an array (W, 6) / (B, W, 6)); more rows are allowed, the last W are used;
* **raw positions**: ``x``, ``y`` and timestamps ``t`` (s), at any rate: resampled onto the dt grid
  by the project's own ingest (:func:`ped_pipeline.trajectories.ingest_recordings`, the ``xy``
  route), as every recording of a run is.

W and dt are the run's observed window (``chunking.chunk_length``) and sample period
(:class:`QuerySettings`, which the predictor builds from its folder's parameters): 50 rows at
10 Hz (dt = 0.1001 s) for SinD and for folders that record no window, 8 rows at 2.5 Hz (0.4 s) for
an ``--env=ethucy`` run. Without settings, the functions below use 50 rows at 0.1001 s.

Velocities and accelerations (``ingest.kinematics: causal``, the default): both routes derive them
from the positions with the function the run's ingest used for every chunk
(:func:`ped_pipeline.trajectories.kinematics.causal_features`, over every row given, then the last
W kept), so the query and the history agree; a samples request's own vx … ay are not used. With
``dataset`` (a ``--env=paper`` run) the samples' columns are used as given. Given W +
``causal_window`` − 1 rows or more, the features equal those of the same rows in a run's chunks;
with exactly W the first rows use the start-of-track rule (docs/data.md, "Kinematics").

Track files (SinD ``Ped_smoothed_tracks.csv``, ``xy`` or ETH/UCY) go through the same ingest
(:func:`read_track_file`). Every problem is a :class:`PredictInputError` naming the pedestrian,
the column or row and what to do; the batch it belongs to is refused as a whole.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ped_pipeline.errors import UserError
from ped_pipeline.selection.instances import CHUNK_LENGTH
from ped_pipeline.trajectories import FEATURES, IngestSettings, ingest_recordings
from ped_pipeline.trajectories.context import UNKNOWN, signal_state_name
from ped_pipeline.trajectories.kinematics import causal_features

logger = logging.getLogger(__name__)

OBSERVED = CHUNK_LENGTH  # samples in a SinD run's observed chunk (5 s at 10 Hz)
RAW_COLUMNS = ("x", "y", "t")
# Optional live context of a query (the last row's values), unknown when absent (docs/predict.md).
SIGNAL_COLUMNS = ("signal_state", "signal_age_s")
# The samples route's time column (if any) may step this much (relative) off dt.
DT_TOLERANCE = 0.1


class PredictInputError(UserError, ValueError):
    """An observed track the predictor cannot use: says which one, what is wrong, what to do."""


@dataclass(frozen=True)
class QuerySettings(IngestSettings):
    """How a query is read: the run's ``ingest`` options (``dt`` its sample period) and its
    observed window, ``observed_rows`` samples (the run's ``chunking.chunk_length``)."""

    observed_rows: int = OBSERVED

    def __post_init__(self) -> None:
        super().__post_init__()
        if isinstance(self.observed_rows, bool) or not (
            isinstance(self.observed_rows, int) and self.observed_rows >= 2
        ):
            raise PredictInputError(
                f"observed window {self.observed_rows!r} rows (chunking.chunk_length of the run's "
                "parameters): expected an integer ≥ 2"
            )

    @classmethod
    def of_run(cls, parameters: Mapping[str, Any], dt: float) -> QuerySettings:
        """The query settings of a run from its predictor folder's ``parameters`` and sample
        period ``dt`` (s): its ``ingest`` and ``chunking.chunk_length``. A folder that records no
        ``ingest`` was made from the dataset's columns (``kinematics: dataset``); one that records
        no ``chunking`` has the 50-row window every run had before it was recorded."""
        ingest = parameters.get("ingest") or {"kinematics": "dataset"}
        chunking = parameters.get("chunking") or {}
        return cls(dt=dt, observed_rows=chunking.get("chunk_length", OBSERVED), **ingest)


def window_of(settings: IngestSettings | None) -> tuple[int, float]:
    """The observed window (rows, dt in s) a query is read with: the run's (``settings`` a
    :class:`QuerySettings`), else 50 rows at ``settings.dt`` (a SinD run's window)."""
    settings = settings or IngestSettings()
    rows = settings.observed_rows if isinstance(settings, QuerySettings) else OBSERVED
    return rows, float(settings.dt)


def _rate(dt: float) -> str:
    return f"{round(1 / dt, 1):g} Hz"  # SinD's 0.1001 s: 10 Hz


@dataclass(frozen=True)
class Observed:
    """One pedestrian's observed chunk.

    Attributes:
        pedestrian: the caller's id (echoed in every answer).
        past: (W, 6) float (W: the run's observed window, 50 for SinD): x y vx vy ax ay at dt,
            oldest first, in the input's coordinates.
        intersection: where it walks (None: the predictor infers it from the position).
        signal_state: the state of the pedestrian signal it faces, as observed live (``red``,
            ``green``, ``yellow``; ``unknown`` when not given).
        signal_age_s: seconds since that signal last changed (NaN: not given).
    """

    pedestrian: str
    past: np.ndarray
    intersection: str | None = None
    signal_state: str = UNKNOWN
    signal_age_s: float = math.nan

    @property
    def p0(self) -> np.ndarray:
        """The last observed position (where the sets start)."""
        return self.past[-1, :2]

    @property
    def v0(self) -> np.ndarray:
        return self.past[-1, 2:4]


def _finite(values: np.ndarray, columns: Sequence[str], who: str) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise PredictInputError(
            f"{who}: {int(bad.sum())} NaN/inf value(s), first in column {columns[col]} at sample "
            f"{row}; give finite numbers"
        )


def _enough(n: int, who: str, settings: IngestSettings | None) -> None:
    rows, dt = window_of(settings)
    if n < rows:
        raise PredictInputError(
            f"{who}: need >= {rows} samples, got {n} (the last {(rows - 1) * dt:.3g} s at "
            f"{_rate(dt)}, the run's observed window)"
        )


def _increasing(t: np.ndarray, who: str) -> None:
    steps = np.diff(t)
    if (steps <= 0).any():
        at = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise PredictInputError(
            f"{who}: time does not increase at sample {at} (t={t[at]:g} s after {t[at - 1]:g} s); "
            "give samples in time order, without repeats"
        )


def observed_features(
    values: np.ndarray, settings: IngestSettings | None = None, row: np.ndarray | None = None
) -> np.ndarray:
    """Samples (n, 6) ``x y vx vy ax ay`` at dt, oldest first, with vx … ay as the run's ingest
    derives them: causally from x, y over all n rows (``kinematics: causal``), or as given.
    ``row`` (n,): each sample's row in its pedestrian's track, to derive many tracks (their rows
    consecutive) in one call (a frame); default one track."""
    settings = settings or IngestSettings()
    if settings.kinematics != "causal":
        return values
    positions = values[:, :2]
    rows = np.arange(len(values)) if row is None else row
    derived = causal_features(positions, rows, settings.dt, settings.causal_window)
    return np.hstack([positions, derived])


def from_samples(
    samples: pd.DataFrame | np.ndarray | Mapping[str, Any],
    pedestrian: str = "0",
    intersection: str | None = None,
    *,
    settings: IngestSettings | None = None,
) -> Observed:
    """An observed chunk from samples at dt (columns ``x y vx vy ax ay``; the last W rows used:
    :func:`window_of`).

    A ``t`` column, if given, must increase by dt (±10 %): samples at another rate go through
    :func:`from_raw` instead. vx … ay: :func:`observed_features` (``settings``: the run's ingest
    options and window; default the project's, causal, 50 rows at 10 Hz).
    """
    who = f"pedestrian {pedestrian}"
    if isinstance(samples, np.ndarray):
        values = np.asarray(samples, dtype=np.float64)
        if values.ndim != 2 or values.shape[1] != len(FEATURES):
            raise PredictInputError(
                f"{who}: expected an array (n, 6) of {' '.join(FEATURES)}, got shape {values.shape}"
            )
        t = None
    else:
        table = pd.DataFrame(samples)
        missing = [c for c in FEATURES if c not in table.columns]
        if missing:
            raise PredictInputError(
                f"{who}: missing columns {', '.join(missing)}; give {' '.join(FEATURES)} "
                f"(samples at dt) or {' '.join(RAW_COLUMNS)} (raw positions)"
            )
        values = _numbers(table, FEATURES, who)
        t = _numbers(table, ("t",), who)[:, 0] if "t" in table.columns else None
    _enough(len(values), who, settings)
    _finite(values, FEATURES, who)
    if t is not None:
        check_sample_times(t, who, settings)
    rows, _ = window_of(settings)
    return Observed(
        str(pedestrian), observed_features(values, settings)[-rows:].copy(), intersection
    )


def check_sample_times(t: np.ndarray, who: str, settings: IngestSettings | None = None) -> None:
    """The ``t`` of samples: finite, increasing, and the last W dt apart (±10 %)."""
    rows, dt = window_of(settings)
    _finite(t[:, None], ("t",), who)
    _increasing(t, who)
    step = float(np.median(np.diff(t[-rows:])))
    if abs(step / dt - 1) > DT_TOLERANCE:
        raise PredictInputError(
            f"{who}: samples {step:.4g} s apart, expected dt={dt:g} s ({_rate(dt)}); give raw "
            "x, y, t without vx vy ax ay to have them resampled"
        )


def _numbers(table: pd.DataFrame, columns: Sequence[str], who: str) -> np.ndarray:
    try:
        return table[list(columns)].to_numpy(dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise PredictInputError(f"{who}: columns {', '.join(columns)} must be numbers ({error})")


def from_raw(
    x: Sequence[float] | np.ndarray,
    y: Sequence[float] | np.ndarray,
    t: Sequence[float] | np.ndarray,
    pedestrian: str = "0",
    intersection: str | None = None,
    *,
    settings: IngestSettings | None = None,
) -> Observed:
    """An observed chunk from raw positions and timestamps (s) at any rate.

    Resampled onto t = k·dt and differentiated by the project's ingest, as an ``xy`` recording is
    (``settings``: its ``ingest`` options, ``kinematics`` included; the frame rate is taken from
    ``t``).
    Rows the ingest quarantines (implausible speeds) are logged; where it splits the track at a
    gap, the last part is used.
    """
    who = f"pedestrian {pedestrian}"
    columns = [np.asarray(v, dtype=np.float64).ravel() for v in (x, y, t)]
    if len({len(c) for c in columns}) != 1:
        raise PredictInputError(
            f"{who}: x, y and t differ in length ({', '.join(str(len(c)) for c in columns)})"
        )
    raw = np.stack(columns, axis=1)
    _finite(raw, RAW_COLUMNS, who)
    _increasing(raw[:, 2], who)
    rows, dt = window_of(settings)
    on_grid = samples_on_grid(raw[:, 2], dt)
    if on_grid < rows:
        span = float(raw[-1, 2] - raw[0, 2]) if len(raw) else 0.0
        raise PredictInputError(
            f"{who}: need >= {rows} samples, got {on_grid} at {_rate(dt)} ({len(raw)} raw "
            f"samples over {span:.3g} s; {(rows - 1) * dt:.3g} s needed)"
        )
    # The ingest's frames are integers: timestamps in microseconds, frame_rate 1e6 frames/s.
    ingest = replace(settings or IngestSettings(), raw_format="xy", frame_rate=1e6, strict=False)
    frames = np.round(raw[:, 2] * 1e6).astype(np.int64)
    text = "frame,agent,x,y\n" + "\n".join(
        f"{f},p,{x:.17g},{y:.17g}" for f, (x, y) in zip(frames, raw[:, :2], strict=True)
    )
    tracks = _ingest({who: text}, ingest)
    return _last_chunks(tracks, who, intersection, settings=settings)[0]


def samples_on_grid(t: np.ndarray, dt: float) -> int:
    """How many samples on the dt grid timestamps ``t`` (s, increasing) span, as
    :func:`from_raw`'s resampling makes them."""
    if not len(t):
        return 0
    return int(math.floor(float(t[-1] - t[0]) / dt + 1e-9)) + 1


def _ingest(texts: Mapping[str, str], settings: IngestSettings) -> pd.DataFrame:
    try:
        tracks, quarantine, _ = ingest_recordings(
            {name: (lambda text=text: text) for name, text in texts.items()}, settings, suffix=""
        )
    except UserError as error:
        raise PredictInputError(error.message) from error
    if len(quarantine):
        counts = quarantine["reason"].value_counts()
        logger.warning(
            "ingest quarantined %d row(s): %s",
            len(quarantine),
            ", ".join(f"{reason}: {n}" for reason, n in counts.items()),
        )
    return tracks


def _last_chunks(
    tracks: pd.DataFrame,
    who: str,
    intersection: str | None,
    track_id: str | None = None,
    *,
    settings: IngestSettings | None = None,
) -> list[Observed]:
    """The last W samples (:func:`window_of`) of every track of ``tracks`` (one ingest output)
    with enough of them; a track split at a gap counts by its last part."""
    rows, dt = window_of(settings)
    ordered = tracks.sort_values(["track_id", "frame"], kind="stable")
    base = ordered["track_id"].str.replace(r"~\d+$", "", regex=True)
    last_part = ordered.groupby(base, sort=False)["t"].transform("max") == ordered.groupby(
        "track_id", sort=False
    )["t"].transform("max")
    ordered = ordered[last_part.to_numpy()]
    out, short = [], {}
    for name, track in ordered.groupby("track_id", sort=False):
        pedestrian = str(name).rsplit("/", maxsplit=1)[-1] if track_id is None else str(track_id)
        if len(track) < rows:
            short[pedestrian] = len(track)
            continue
        values = track[list(FEATURES)].to_numpy(dtype=np.float64)[-rows:]
        out.append(Observed(pedestrian, values, intersection))
    if not out:
        n = max(short.values()) if short else 0
        raise PredictInputError(
            f"{who}: need >= {rows} samples, got {n}"
            + (f" (after resampling to {_rate(dt)})" if short else "")
        )
    if short:
        logger.warning(
            "%d track(s) with fewer than %d samples left out: %s",
            len(short),
            rows,
            ", ".join(f"{k} ({v})" for k, v in list(short.items())[:10]),
        )
    return out


def detect_format(header: str) -> str:
    """``sind`` when the header names SinD's track_id and timestamp_ms columns, else ``xy`` (an
    ETH/UCY file, ``frame ped x y`` without header, looks like one: name it, ``ethucy``)."""
    names = {f.strip().strip('"') for f in header.split(",")}
    return "sind" if {"track_id", "timestamp_ms"} <= names else "xy"


def read_tracks(
    path: str | Path,
    *,
    raw_format: str | None = None,
    frame_rate: float = 10.0,
    settings: IngestSettings | None = None,
) -> pd.DataFrame:
    """A SinD ``Ped_smoothed_tracks.csv``, ``xy`` or ETH/UCY file through the project's ingest, as
    a run reads a recording (``settings``: the run's ``ingest`` options, ``kinematics`` and ``dt``
    included; format as given or detected from the header, frame rate as given: ETH/UCY's is 25):
    its tracks at dt (the columns of ``tracks``)."""
    file = Path(path)
    if not file.is_file():
        raise PredictInputError(f"{file}: no such file")
    text = file.read_text(encoding="utf-8", errors="replace")
    header = next((line for line in text.splitlines() if line.strip()), "")
    fmt = raw_format or detect_format(header)
    settings = replace(
        settings or IngestSettings(),
        raw_format=fmt,
        frame_rate=10.0 if fmt == "sind" else frame_rate,
    )
    return _ingest({str(file): text}, settings)


def read_track_file(
    path: str | Path,
    *,
    raw_format: str | None = None,
    track_id: str | None = None,
    frame_rate: float = 10.0,
    intersection: str | None = None,
    settings: IngestSettings | None = None,
) -> list[Observed]:
    """Every track of a SinD ``Ped_smoothed_tracks.csv``, ``xy`` or ETH/UCY file with ≥ W samples,
    from its last W (the run's window, :func:`window_of`: 50 for SinD; ``track_id``: only that
    one, an error if it is too short or absent).

    The file goes through the project's ingest (docs/data.md) as a recording would (``settings``:
    its ``ingest`` options and window, ``kinematics`` included; format and frame rate as given
    here); tracks too short are logged with their counts.
    """
    file = Path(path)
    tracks = read_tracks(file, raw_format=raw_format, frame_rate=frame_rate, settings=settings)
    if track_id is not None:
        raw_ids = tracks["track_id"].str.split("/").str[-1].str.replace(r"~\d+$", "", regex=True)
        mine = tracks[raw_ids.eq(str(track_id)).to_numpy()]
        if mine.empty:
            known = sorted(set(raw_ids))
            raise PredictInputError(
                f"{file}: no track {track_id!r}; it has {len(known)} track(s), e.g. "
                + ", ".join(known[:5])
            )
        return _last_chunks(
            mine, f"{file}, track {track_id}", intersection, track_id, settings=settings
        )
    return _last_chunks(tracks, str(file), intersection, settings=settings)


def as_observed(
    data: Any, intersection: str | None = None, *, settings: IngestSettings | None = None
) -> list[Observed]:
    """The predictor's inputs as a list of :class:`Observed`.

    Accepts an :class:`Observed` or a list of them (used as they are); an array (W, 6) or
    (B, W, 6) (W: the run's observed window, 50 for SinD); a table of samples (columns ``x y vx vy ax ay``, optional ``t``) or of raw
    positions (``x y t``), with an optional ``pedestrian`` column (one pedestrian per value, rows in
    time order) and an optional ``intersection`` column; or a mapping of columns (the JSON
    ``{"x": [...], ...}``). ``settings``: the run's ingest options and window (default the
    project's: causal velocities and accelerations, derived as the run's chunks were, 50 rows at
    10 Hz; module docstring).
    """
    if isinstance(data, Observed):
        return [data]
    if isinstance(data, list | tuple) and data and all(isinstance(d, Observed) for d in data):
        return list(data)
    if isinstance(data, np.ndarray):
        values = np.asarray(data, dtype=np.float64)
        if values.ndim == 2:
            values = values[None]
        if values.ndim != 3:
            raise PredictInputError(
                f"expected an array (n, 6) or (B, n, 6) of {' '.join(FEATURES)}, "
                f"got shape {values.shape}"
            )
        return [
            from_samples(v, str(i), intersection, settings=settings) for i, v in enumerate(values)
        ]
    table = pd.DataFrame(data)
    if table.empty:
        raise PredictInputError("no observed samples given")
    groups = (
        table.groupby(table["pedestrian"].astype(str), sort=False)
        if "pedestrian" in table.columns
        else [("0", table)]
    )
    out = []
    for pedestrian, rows in groups:
        where = intersection
        if "intersection" in rows.columns:
            names = rows["intersection"].dropna().astype(str).unique()
            if len(names) > 1:
                raise PredictInputError(
                    f"pedestrian {pedestrian}: several intersections {sorted(names)}; give one"
                )
            where = names[0] if len(names) else intersection
        raw = not any(c in rows.columns for c in FEATURES[2:]) and set(RAW_COLUMNS) <= set(
            rows.columns
        )
        if raw:
            out.append(
                from_raw(
                    _numbers(rows, ("x",), f"pedestrian {pedestrian}")[:, 0],
                    _numbers(rows, ("y",), f"pedestrian {pedestrian}")[:, 0],
                    _numbers(rows, ("t",), f"pedestrian {pedestrian}")[:, 0],
                    pedestrian,
                    where,
                    settings=settings,
                )
            )
        else:
            out.append(from_samples(rows, pedestrian, where, settings=settings))
        out[-1] = with_live_signal(out[-1], rows)
    return out


def with_live_signal(observed: Observed, rows: pd.DataFrame) -> Observed:
    """``observed`` with the signal of its rows' optional ``signal_state`` / ``signal_age_s``
    columns (:func:`live_signal` of the last row; absent: unknown)."""
    if not any(c in rows.columns for c in SIGNAL_COLUMNS):
        return observed
    state, age = live_signal(
        *(rows[c].iloc[-1] if c in rows.columns else None for c in SIGNAL_COLUMNS),
        f"pedestrian {observed.pedestrian}, last row",
    )
    return replace(observed, signal_state=state, signal_age_s=age)


def live_signal(state: Any, age: Any, who: str) -> tuple[str, float]:
    """A query's signal state and age (s) as given (None / empty: unknown, NaN), checked."""
    try:
        name = signal_state_name(state)
    except ValueError as error:
        raise PredictInputError(f"{who}: {error}") from error
    if age is None or (not isinstance(age, str) and pd.isna(age)) or age == "":
        return name, math.nan
    seconds = pd.to_numeric(pd.Series([age]), errors="coerce").iloc[0]
    if not (math.isfinite(seconds) and seconds >= 0):
        raise PredictInputError(
            f"{who}: signal_age_s {age!r} is no time in s ≥ 0 (leave it empty when not known)"
        )
    return name, float(seconds)
