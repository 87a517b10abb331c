"""One pedestrian's observed track, checked, as the predictor needs it (docs/predict.md).

Two inputs, each single or batched:

* **samples**: the last 50 samples at 10 Hz (dt = 0.1001 s) with columns ``x y vx vy ax ay``
  (a table, or an array (50, 6) / (B, 50, 6)); more rows are allowed, the last 50 are used;
* **raw positions**: ``x``, ``y`` and timestamps ``t`` (s), at any rate: resampled onto the dt grid
  by the project's own ingest (:func:`ped_pipeline.trajectories.ingest_recordings`, the ``xy``
  route), as every recording of a run is.

Velocities and accelerations (``ingest.kinematics: causal``, the default): both routes derive them
from the positions with the function the run's ingest used for every chunk
(:func:`ped_pipeline.trajectories.kinematics.causal_features`, over every row given, then the last
50 kept), so the query and the history agree; a samples request's own vx … ay are not used. With
``dataset`` (a ``--env=paper`` run) the samples' columns are used as given. Given 50 +
``causal_window`` − 1 rows or more, the features equal those of the same rows in a run's chunks;
with exactly 50 the first rows use the start-of-track rule (docs/data.md, "Kinematics").

Track files (SinD ``Ped_smoothed_tracks.csv`` or ``xy``) go through the same ingest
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
from ped_pipeline.trajectories import DT, FEATURES, IngestSettings, ingest_recordings
from ped_pipeline.trajectories.kinematics import causal_features

logger = logging.getLogger(__name__)

OBSERVED = CHUNK_LENGTH  # samples in an observed chunk (5 s at 10 Hz)
RAW_COLUMNS = ("x", "y", "t")
# The samples route's time column (if any) may step this much (relative) off dt.
DT_TOLERANCE = 0.1


class PredictInputError(UserError, ValueError):
    """An observed track the predictor cannot use: says which one, what is wrong, what to do."""


@dataclass(frozen=True)
class Observed:
    """One pedestrian's observed chunk.

    Attributes:
        pedestrian: the caller's id (echoed in every answer).
        past: (50, 6) float: x y vx vy ax ay at dt, oldest first, in the input's coordinates.
        intersection: where it walks (None: the predictor infers it from the position).
    """

    pedestrian: str
    past: np.ndarray
    intersection: str | None = None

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


def _enough(n: int, who: str) -> None:
    if n < OBSERVED:
        raise PredictInputError(
            f"{who}: need >= {OBSERVED} samples, got {n} (the last 5 s at 10 Hz)"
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
    """An observed chunk from samples at dt (columns ``x y vx vy ax ay``; the last 50 rows used).

    A ``t`` column, if given, must increase by dt (±10 %): samples at another rate go through
    :func:`from_raw` instead. vx … ay: :func:`observed_features` (``settings``: the run's ingest
    options; default the project's, causal).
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
                f"(samples at 10 Hz) or {' '.join(RAW_COLUMNS)} (raw positions)"
            )
        values = _numbers(table, FEATURES, who)
        t = _numbers(table, ("t",), who)[:, 0] if "t" in table.columns else None
    _enough(len(values), who)
    _finite(values, FEATURES, who)
    if t is not None:
        check_sample_times(t, who)
    return Observed(
        str(pedestrian), observed_features(values, settings)[-OBSERVED:].copy(), intersection
    )


def check_sample_times(t: np.ndarray, who: str) -> None:
    """The ``t`` of samples: finite, increasing, and the last 50 dt apart (±10 %)."""
    _finite(t[:, None], ("t",), who)
    _increasing(t, who)
    step = float(np.median(np.diff(t[-OBSERVED:])))
    if abs(step / DT - 1) > DT_TOLERANCE:
        raise PredictInputError(
            f"{who}: samples {step:.4g} s apart, expected dt={DT} s (10 Hz); give raw x, y, t "
            "without vx vy ax ay to have them resampled"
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
    span = float(raw[-1, 2] - raw[0, 2]) if len(raw) else 0.0
    on_grid = int(math.floor(span / DT + 1e-9)) + 1 if len(raw) else 0
    if on_grid < OBSERVED:
        raise PredictInputError(
            f"{who}: need >= {OBSERVED} samples, got {on_grid} at 10 Hz ({len(raw)} raw samples "
            f"over {span:.3g} s; {(OBSERVED - 1) * DT:.3g} s needed)"
        )
    # The ingest's frames are integers: timestamps in microseconds, frame_rate 1e6 frames/s.
    ingest = replace(settings or IngestSettings(), raw_format="xy", frame_rate=1e6, strict=False)
    frames = np.round(raw[:, 2] * 1e6).astype(np.int64)
    text = "frame,agent,x,y\n" + "\n".join(
        f"{f},p,{x:.17g},{y:.17g}" for f, (x, y) in zip(frames, raw[:, :2], strict=True)
    )
    tracks = _ingest({who: text}, ingest)
    return _last_chunks(tracks, who, intersection)[0]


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
    tracks: pd.DataFrame, who: str, intersection: str | None, track_id: str | None = None
) -> list[Observed]:
    """The last 50 samples of every track of ``tracks`` (one ingest output) with enough of them;
    a track split at a gap counts by its last part."""
    ordered = tracks.sort_values(["track_id", "frame"], kind="stable")
    base = ordered["track_id"].str.replace(r"~\d+$", "", regex=True)
    last_part = ordered.groupby(base, sort=False)["t"].transform("max") == ordered.groupby(
        "track_id", sort=False
    )["t"].transform("max")
    ordered = ordered[last_part.to_numpy()]
    out, short = [], {}
    for name, track in ordered.groupby("track_id", sort=False):
        pedestrian = str(name).rsplit("/", maxsplit=1)[-1] if track_id is None else str(track_id)
        if len(track) < OBSERVED:
            short[pedestrian] = len(track)
            continue
        values = track[list(FEATURES)].to_numpy(dtype=np.float64)[-OBSERVED:]
        out.append(Observed(pedestrian, values, intersection))
    if not out:
        n = max(short.values()) if short else 0
        raise PredictInputError(
            f"{who}: need >= {OBSERVED} samples, got {n}"
            + (" (after resampling to 10 Hz)" if short else "")
        )
    if short:
        logger.warning(
            "%d track(s) with fewer than %d samples left out: %s",
            len(short),
            OBSERVED,
            ", ".join(f"{k} ({v})" for k, v in list(short.items())[:10]),
        )
    return out


def detect_format(header: str) -> str:
    """``sind`` when the header names SinD's track_id and timestamp_ms columns, else ``xy``."""
    names = {f.strip().strip('"') for f in header.split(",")}
    return "sind" if {"track_id", "timestamp_ms"} <= names else "xy"


def read_tracks(
    path: str | Path,
    *,
    raw_format: str | None = None,
    frame_rate: float = 10.0,
    settings: IngestSettings | None = None,
) -> pd.DataFrame:
    """A SinD ``Ped_smoothed_tracks.csv`` or ``xy`` file through the project's ingest, as a run
    reads a recording (``settings``: the run's ``ingest`` options, ``kinematics`` included; format
    as given or detected from the header, frame rate as given): its tracks at dt (the columns of
    ``tracks``)."""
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
    """Every track of a SinD ``Ped_smoothed_tracks.csv`` or ``xy`` file with ≥ 50 samples, from
    its last 50 (``track_id``: only that one, an error if it is too short or absent).

    The file goes through the project's ingest (docs/data.md) as a recording would (``settings``:
    its ``ingest`` options, ``kinematics`` included; format and frame rate as given here); tracks
    too short are logged with their counts.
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
        return _last_chunks(mine, f"{file}, track {track_id}", intersection, track_id)
    return _last_chunks(tracks, str(file), intersection)


def as_observed(
    data: Any, intersection: str | None = None, *, settings: IngestSettings | None = None
) -> list[Observed]:
    """The predictor's inputs as a list of :class:`Observed`.

    Accepts an :class:`Observed` or a list of them (used as they are); an array (50, 6) or
    (B, 50, 6); a table of samples (columns ``x y vx vy ax ay``, optional ``t``) or of raw
    positions (``x y t``), with an optional ``pedestrian`` column (one pedestrian per value, rows in
    time order) and an optional ``intersection`` column; or a mapping of columns (the JSON
    ``{"x": [...], ...}``). ``settings``: the run's ingest options (default the project's: causal
    velocities and accelerations, derived as the run's chunks were; module docstring).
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
                f"expected an array (50, 6) or (B, 50, 6) of {' '.join(FEATURES)}, "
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
    return out
