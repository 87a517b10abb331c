"""Raw recordings → one table of samples, with every bad row or file quarantined, never lost.

Two formats: SinD's ``Ped_smoothed_tracks.csv`` (positions, velocities and accelerations at
dt = 0.1001 s) and plain ``xy`` text files (frame, agent id, x, y) that are resampled onto dt and
differentiated with a Savitzky–Golay filter. Ids follow docs/method.md §8.

Files are read line by line: every non-blank line after the header is one row, known by its line
number in the file, and a bad row is quarantined alone; only an unusable header quarantines a whole
file. Every row read is kept, quarantined, or counted in a track listed as dropped.
"""

from __future__ import annotations

import csv
import fnmatch
import io
import logging
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any

import numpy as np
import pandas as pd
from pydantic import Field, SkipValidation
from scipy.signal import savgol_filter

from ped_pipeline.errors import UserError
from ped_pipeline.parameter_model import section

logger = logging.getLogger(__name__)

DT = 0.1001
# SinD's Ped_smoothed_tracks.csv layout (the demo writes it too); agent_type may be absent.
SIND_COLUMNS = (
    "track_id",
    "frame_id",
    "timestamp_ms",
    "agent_type",
    "x",
    "y",
    "vx",
    "vy",
    "ax",
    "ay",
)
SIND_REQUIRED = tuple(c for c in SIND_COLUMNS if c != "agent_type")
SIND_NUMERIC = ("frame_id", "timestamp_ms", "x", "y", "vx", "vy", "ax", "ay")
TRACK_COLUMNS = (
    "intersection",
    "recording",
    "track_id",
    "frame",
    "t",
    "x",
    "y",
    "vx",
    "vy",
    "ax",
    "ay",
)
QUARANTINE_COLUMNS = ("recording", "file", "row", "reason")
RAW_FORMATS = ("sind", "xy")
PART_SEPARATOR = "~"  # a track split at a frame gap: <id>, <id>~1, <id>~2 …
# A SinD frame_rate may differ this much (relative) from the rate its timestamps give.
FRAME_RATE_TOLERANCE = 0.1


class InputDataError(UserError, ValueError):
    """Bad input met with ``strict=true``, or no valid sample at all: names the file and row."""


class SettingsError(UserError, ValueError):
    """A parameter with an impossible value, or one the data contradict: names the parameter."""


def positive_number(name: str, value: Any, unit: str = "") -> float:
    """``value`` as a float if it is a finite number > 0, else a :class:`SettingsError`."""
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise SettingsError(
            f"{name}={value!r} must be a positive number{f' ({unit})' if unit else ''}; "
            f"set it in conf/base/parameters_data_processing.yml or with --params={name}=<value>"
        )
    return float(value)


def positive_integer(name: str, value: Any) -> int:
    """``value`` if it is an integer ≥ 1, else a :class:`SettingsError`."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise SettingsError(
            f"{name}={value!r} must be an integer ≥ 1; "
            f"set it in conf/base/parameters_data_processing.yml or with --params={name}=<value>"
        )
    return value


@section("ingest", error=SettingsError)
class IngestSettings:
    """How raw recordings are read and which values are physically plausible.

    The top-level parameters ``raw_format``, ``frame_rate``, ``dt``, ``strict`` and the ``ingest``
    group of ``parameters_data_processing.yml`` (docs/data.md). Every value is checked here, once,
    before any file is read.

    The values are checked by ``__post_init__`` (not by type), so that each message names the
    key and where to set it.
    """

    raw_format: Annotated[SkipValidation[str], Field(description="sind or xy")] = "sind"
    frame_rate: Annotated[
        SkipValidation[float],
        Field(
            description="frames per second of the files' frame numbers (xy: turns frames into "
            "time; SinD: must agree with the timestamps)"
        ),
    ] = 10.0
    dt: Annotated[
        SkipValidation[float], Field(description="s, the sample period of the output grid")
    ] = DT
    strict: Annotated[
        SkipValidation[bool],
        Field(description="stop at the first bad row or file instead of quarantining it"),
    ] = False
    savgol_window: Annotated[
        SkipValidation[int], Field(description="xy only: Savitzky–Golay window (samples)")
    ] = 7
    savgol_order: Annotated[
        SkipValidation[int], Field(description="xy only: Savitzky–Golay polynomial order")
    ] = 2
    gap_factor: Annotated[
        SkipValidation[float],
        Field(description="xy only: a frame step above gap_factor × the median step is a gap"),
    ] = 1.5
    max_abs_position: Annotated[
        SkipValidation[float],
        Field(description="m; a row with |x| or |y| above it is quarantined (1e7 admits UTM)"),
    ] = 1.0e7
    max_speed: Annotated[
        SkipValidation[float],
        Field(
            description="m/s; a SinD row with a faster (vx, vy), or an xy row reached and left "
            "faster than this, is quarantined (above the sprint record, 12.4 m/s)"
        ),
    ] = 12.5
    max_acceleration: Annotated[
        SkipValidation[float],
        Field(description="m/s²; a SinD row with a larger (ax, ay) is quarantined"),
    ] = 10.0

    def __post_init__(self) -> None:
        if self.raw_format not in RAW_FORMATS:
            raise SettingsError(f"raw_format={self.raw_format!r}: expected one of {RAW_FORMATS}")
        if not isinstance(self.strict, bool):
            raise SettingsError(f"strict={self.strict!r} must be true or false")
        positive_number("frame_rate", self.frame_rate, "frames per second")
        positive_number("dt", self.dt, "s")
        positive_integer("ingest.savgol_window", self.savgol_window)
        if isinstance(self.savgol_order, bool) or not isinstance(self.savgol_order, int):
            raise SettingsError(f"ingest.savgol_order={self.savgol_order!r} must be an integer")
        if not 0 <= self.savgol_order < self.savgol_window:
            raise SettingsError(
                f"ingest.savgol_order={self.savgol_order} must be ≥ 0 and below "
                f"ingest.savgol_window={self.savgol_window}"
            )
        if positive_number("ingest.gap_factor", self.gap_factor) < 1:
            raise SettingsError(f"ingest.gap_factor={self.gap_factor} must be ≥ 1")
        positive_number("ingest.max_abs_position", self.max_abs_position, "m")
        positive_number("ingest.max_speed", self.max_speed, "m/s")
        positive_number("ingest.max_acceleration", self.max_acceleration, "m/s²")

    @classmethod
    def from_params(  # noqa: PLR0913 (the parameter file's top-level keys, by name)
        cls,
        *,
        raw_format: str,
        frame_rate: float,
        dt: float,
        strict: bool,
        ingest: Mapping[str, Any] | None,
    ) -> IngestSettings:
        """From the top-level parameters and the ``ingest`` group."""
        return cls(
            raw_format=raw_format, frame_rate=frame_rate, dt=dt, strict=strict, **ingest or {}
        )


@dataclass
class Quarantine:
    """Collects bad rows and files; with ``strict`` the first problem stops the run instead."""

    strict: bool = False
    parts: list[pd.DataFrame] = field(default_factory=list)

    def add(
        self, recording: str, file: str, rows: np.ndarray | None, reason: str | np.ndarray
    ) -> None:
        """Quarantine ``rows`` (file line numbers; None = the whole file) for ``reason``."""
        line = np.array([pd.NA], dtype=object) if rows is None else np.asarray(rows)
        if len(line) == 0:
            return
        reasons = np.broadcast_to(np.asarray(reason, dtype=object), line.shape)
        if self.strict:
            where = "" if rows is None else f", row {line[0]}"
            raise InputDataError(f"{file}{where}: {reasons[0]} (set strict=false to quarantine it)")
        self.parts.append(
            pd.DataFrame(
                {
                    "recording": recording,
                    "file": file,
                    "row": pd.array(line, dtype="Int64"),
                    "reason": reasons,
                }
            )
        )

    def table(self) -> pd.DataFrame:
        if not self.parts:
            return pd.DataFrame(
                {c: pd.Series(dtype="Int64" if c == "row" else "str") for c in QUARANTINE_COLUMNS}
            )
        return pd.concat(self.parts, ignore_index=True)


@dataclass
class Source:
    """The file being read: where its bad rows go, and how many rows it had."""

    recording: str
    file: str
    quarantine: Quarantine
    rows_in: int = 0
    whole_file: bool = False

    def reject(
        self,
        rows: pd.DataFrame,
        bad: np.ndarray,
        reason: str | Callable[[np.ndarray], list[str]],
    ) -> pd.DataFrame:
        """Quarantine the ``bad`` rows (by their ``_line``); return the others.

        ``reason`` is one text, or a function of the bad rows' positions giving one text each.
        """
        bad = np.asarray(bad, dtype=bool)
        if bad.any():
            reasons = reason if isinstance(reason, str) else np.array(reason(np.flatnonzero(bad)))
            self.quarantine.add(self.recording, self.file, rows["_line"].to_numpy()[bad], reasons)
        return rows[~bad]

    def reject_file(self, reason: str) -> None:
        """Quarantine the whole file (its header is unusable): every row of it counts as lost."""
        self.quarantine.add(self.recording, self.file, None, reason)
        self.whole_file = True


def intersection_of(recording: str, intersections: Mapping[str, Mapping] | None) -> str:
    """The place whose coordinates ``recording`` shares: a conf entry listing it, else its first folder."""
    for name, entry in (intersections or {}).items():
        if any(
            fnmatch.fnmatch(recording, pattern) for pattern in (entry or {}).get("recordings", [])
        ):
            return name
    return recording.split("/", maxsplit=1)[0]


def _lines(text: str) -> tuple[np.ndarray, list[str]]:
    """The non-blank lines of ``text`` with their 1-based line numbers."""
    numbered = [(n, line) for n, line in enumerate(text.splitlines(), start=1) if line.strip()]
    return np.array([n for n, _ in numbered], dtype=np.int64), [line for _, line in numbered]


def _fields(line: str, comma: bool) -> list[str]:
    """One line's fields: CSV (quotes honoured within the line) or whitespace separated."""
    return [f.strip() for f in (next(csv.reader([line]), []) if comma else line.split())]


def _table(
    texts: list[str], lines: np.ndarray, columns: list[str], comma: bool, source: Source
) -> pd.DataFrame:
    """The rows as a table of strings with their ``_line``; rows of another width are quarantined.

    Without quotes a line's width is its separator count, and the rows of the right width go
    through pandas' C parser in one piece (one line is one row); with quotes each line is parsed
    alone, so a broken quote spoils its own line only.
    """
    quoted = comma and any('"' in t for t in texts)
    if quoted:
        split = [_fields(t, comma) for t in texts]
        width = np.array([len(f) for f in split], dtype=np.int64)
    elif comma:
        width = np.array([t.count(",") + 1 for t in texts], dtype=np.int64)
    else:
        width = np.array([len(t.split()) for t in texts], dtype=np.int64)
    wrong = width != len(columns)
    source.reject(
        pd.DataFrame({"_line": lines}),
        wrong,
        lambda where: [f"{w} fields, expected {len(columns)} as the header" for w in width[where]],
    )
    good = [t for t, w in zip(texts, wrong, strict=True) if not w]
    if not good:
        table = pd.DataFrame({c: pd.Series(dtype=str) for c in columns})
    elif quoted:
        table = pd.DataFrame(
            [f for f, w in zip(split, wrong, strict=True) if not w], columns=columns
        )
    else:
        table = pd.read_csv(
            io.StringIO("\n".join(good)),
            sep="," if comma else r"\s+",
            header=None,
            names=columns,
            dtype=str,
            keep_default_na=False,
            skip_blank_lines=False,
        )
    table["_line"] = lines[~wrong]
    return table


def _numeric_rows(rows: pd.DataFrame, columns: tuple[str, ...], source: Source) -> pd.DataFrame:
    """Parse ``columns`` as floats; rows with a non-numeric, NaN or infinite value are quarantined."""
    if rows.empty:
        return rows.astype(dict.fromkeys(columns, float))
    raw = rows[list(columns)]
    values = raw.apply(pd.to_numeric, errors="coerce").astype(float)
    text_nan = raw.apply(
        lambda c: c.str.strip().str.lower().isin(["nan", "", "inf", "-inf", "+inf"])
    )
    not_numeric = values.isna().to_numpy() & ~text_nan.to_numpy()
    not_finite = ~np.isfinite(values.to_numpy(dtype=float)) & ~not_numeric
    names = np.array(columns)
    bad = not_numeric.any(axis=1) | not_finite.any(axis=1)

    def reasons(where: np.ndarray) -> list[str]:
        return [
            "; ".join(
                [f"non-numeric {c}" for c in names[not_numeric[i]]]
                + [f"NaN or inf in {c}" for c in names[not_finite[i]]]
            )
            for i in where
        ]

    parsed = rows.drop(columns=list(columns)).join(values)
    return source.reject(parsed, bad, reasons)


def _plausible_rows(
    samples: pd.DataFrame, frame_name: str, settings: IngestSettings, source: Source
) -> pd.DataFrame:
    """Quarantine empty ids, fractional frames and rows beyond the plausible bounds (row by row)."""
    samples = source.reject(samples, samples["raw_id"].eq("").to_numpy(), "empty track id")
    frames = samples["frame"].to_numpy()
    samples = source.reject(
        samples,
        frames != np.round(frames),
        lambda where: [f"fractional {frame_name} {f:g}" for f in frames[where]],
    )
    far = np.maximum(samples["x"].abs(), samples["y"].abs()).to_numpy()
    samples = source.reject(
        samples,
        far > settings.max_abs_position,
        f"|x| or |y| above ingest.max_abs_position={settings.max_abs_position:g} m",
    )
    if {"vx", "ax"} <= set(samples.columns):
        speed = np.hypot(samples["vx"], samples["vy"]).to_numpy()
        samples = source.reject(
            samples,
            speed > settings.max_speed,
            f"speed above ingest.max_speed={settings.max_speed:g} m/s",
        )
        acceleration = np.hypot(samples["ax"], samples["ay"]).to_numpy()
        samples = source.reject(
            samples,
            acceleration > settings.max_acceleration,
            f"acceleration above ingest.max_acceleration={settings.max_acceleration:g} m/s²",
        )
    return samples


def _drop_duplicates_and_time_reversals(
    samples: pd.DataFrame, time_column: str, source: Source
) -> pd.DataFrame:
    """Keep the first of duplicate (track, frame) rows and drop rows whose time does not increase."""
    samples = samples.sort_values(["raw_id", "frame", "_line"], kind="stable")
    samples = source.reject(
        samples,
        samples.duplicated(["raw_id", "frame"], keep="first").to_numpy(),
        "duplicate (track, frame) row",
    )
    # A time that does not exceed the running maximum of its track is a reversal.
    running_max = samples.groupby("raw_id", sort=False)[time_column].cummax().shift(1)
    same_track = samples["raw_id"].eq(samples["raw_id"].shift(1))
    reversed_time = (same_track & (samples[time_column] <= running_max)).to_numpy()
    return source.reject(samples, reversed_time, "non-increasing timestamp within its track")


def split_at(samples: pd.DataFrame, breaks: np.ndarray) -> pd.Series:
    """Track ids with a part suffix after each row where ``breaks`` is True.

    ``samples`` is sorted by (raw_id, frame). The first part keeps the raw id, later parts are
    ``<id>~1``, ``<id>~2`` …
    """
    part = pd.Series(np.asarray(breaks, dtype=int), index=samples.index)
    part = part.groupby(samples["raw_id"], sort=False).cumsum()
    return samples["raw_id"].where(part == 0, samples["raw_id"] + PART_SEPARATOR + part.astype(str))


def base_track_ids(track_ids: Iterable[str]) -> np.ndarray:
    """The base pedestrian of each track id: ``…/P3~1`` and ``…/P3~2`` (the parts of a track split
    at a frame gap, :func:`split_at`) → ``…/P3``; an id without a part suffix is its own base."""
    ids = pd.Series(list(track_ids), dtype=object)
    return ids.str.replace(rf"{PART_SEPARATOR}\d+$", "", regex=True).to_numpy(dtype=object)


def _frame_steps(samples: pd.DataFrame) -> pd.Series:
    return samples.groupby("raw_id", sort=False)["frame"].diff()


def _check_sind_frame_rate(samples: pd.DataFrame, settings: IngestSettings, file: str) -> None:
    """``frame_rate`` must agree with the rate the file's frame ids and timestamps give."""
    steps = _frame_steps(samples)
    seconds = samples.groupby("raw_id", sort=False)["timestamp_ms"].diff() / 1000.0
    rates = (steps / seconds).dropna()
    if rates.empty:
        return
    implied = float(rates.median())
    if abs(settings.frame_rate / implied - 1) > FRAME_RATE_TOLERANCE:
        raise SettingsError(
            f"{file}: frame_rate={settings.frame_rate:g} but its frame ids and timestamps give "
            f"{implied:.4g} frames/s; set frame_rate={implied:.4g} (SinD: 10) or leave its default"
        )


def parse_sind(
    text: str, source: Source, settings: IngestSettings
) -> tuple[pd.DataFrame, int, dict]:
    """One SinD ``Ped_smoothed_tracks.csv`` → samples (raw_id, frame, t, x … ay), the gap splits, and
    no track too short (SinD is not resampled: every row kept is a sample)."""
    lines, texts = _lines(text)
    if not texts:
        source.reject_file("empty file")
        return pd.DataFrame(), 0, {}
    header = _fields(texts[0], comma=True)
    source.rows_in = len(texts) - 1
    missing = [c for c in SIND_REQUIRED if c not in header]
    twice = sorted({c for c in header if header.count(c) > 1})
    if missing or twice:
        source.reject_file(
            f"missing columns: {', '.join(missing)}" if missing else f"columns twice: {twice}"
        )
        return pd.DataFrame(), 0, {}
    rows = _table(texts[1:], lines[1:], header, True, source)
    if "agent_type" in rows.columns:
        other = rows["agent_type"].str.strip().ne("pedestrian").to_numpy()
        rows = source.reject(rows, other, "agent_type is not pedestrian")
    rows = rows.rename(columns={"track_id": "raw_id"})[["raw_id", *SIND_NUMERIC, "_line"]]
    rows["raw_id"] = rows["raw_id"].str.strip()
    samples = _numeric_rows(rows, SIND_NUMERIC, source).rename(columns={"frame_id": "frame"})
    samples = _plausible_rows(samples, "frame_id", settings, source)
    if samples.empty:
        return pd.DataFrame(), 0, {}
    samples = _drop_duplicates_and_time_reversals(samples, "timestamp_ms", source)
    _check_sind_frame_rate(samples, settings, source.file)
    samples["t"] = samples.pop("timestamp_ms") / 1000.0
    gaps = (_frame_steps(samples) > 1).to_numpy()
    samples["track_id"] = split_at(samples, gaps)
    return samples, int(gaps.sum()), {}


def _looks_numeric(fields_: list[str]) -> bool:
    return bool(fields_) and all(pd.notna(pd.to_numeric(f, errors="coerce")) for f in fields_)


def _step_speeds(samples: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Speed (m/s) from each row's predecessor in its track, and to its successor (NaN at ends)."""
    by_track = samples.groupby("raw_id", sort=False)
    into = np.hypot(by_track["x"].diff(), by_track["y"].diff()) / by_track["t_source"].diff()
    out_of = into.groupby(samples["raw_id"], sort=False).shift(-1)
    return into.to_numpy(dtype=float), out_of.to_numpy(dtype=float)


def _check_xy_frame_rate(into: np.ndarray, settings: IngestSettings, file: str) -> None:
    """A ``frame_rate`` that makes a tenth of the file's steps faster than any pedestrian is wrong.

    The 90th percentile, not the maximum (a few bad rows are the quarantine's) nor the median (a
    file of people mostly standing would hide a wrong rate).
    """
    steps = into[np.isfinite(into)]
    if steps.size == 0:
        return
    fast = float(np.quantile(steps, 0.9))
    if fast > settings.max_speed:
        raise SettingsError(
            f"{file}: frame_rate={settings.frame_rate:g} makes a tenth of its steps faster than "
            f"{fast:.4g} m/s, above ingest.max_speed={settings.max_speed:g} m/s (no pedestrian "
            "is that fast); set frame_rate to the frames per second of the frame numbers"
        )


def parse_xy(text: str, source: Source, settings: IngestSettings) -> tuple[pd.DataFrame, int, dict]:
    """A text file of ``frame, agent id, x, y`` rows (comma or whitespace separated, header optional).

    Each track is resampled onto the global grid t = k·dt by linear interpolation, split where its
    frame numbers jump by more than ``gap_factor`` times the file's median step or where it jumps
    faster than ``max_speed``, and differentiated with a Savitzky–Golay filter for velocities and
    accelerations. Returns the samples, the splits and the tracks too short to resample (id → rows).
    """
    lines, texts = _lines(text)
    if not texts:
        source.reject_file("empty file")
        return pd.DataFrame(), 0, {}
    comma = "," in texts[0]
    first = _fields(texts[0], comma)
    header = not _looks_numeric(first)
    source.rows_in = len(texts) - int(header)
    if len(first) < 4:
        source.reject_file(
            f"missing columns: expected frame, agent id, x, y; found {len(first)} column(s)"
        )
        return pd.DataFrame(), 0, {}
    names = ["frame", "raw_id", "x", "y", *(f"_extra{i}" for i in range(len(first) - 4))]
    start = int(header)
    rows = _table(texts[start:], lines[start:], names, comma, source)
    rows = rows[["frame", "raw_id", "x", "y", "_line"]].assign(raw_id=rows["raw_id"].str.strip())
    samples = _numeric_rows(rows, ("frame", "x", "y"), source)
    samples = _plausible_rows(samples, "frame", settings, source)
    if samples.empty:
        return pd.DataFrame(), 0, {}
    samples = _drop_duplicates_and_time_reversals(samples, "frame", source)
    samples["t_source"] = samples["frame"] / settings.frame_rate
    into, out_of = _step_speeds(samples)
    _check_xy_frame_rate(into, settings, source.file)
    # A row reached and left too fast is a spike; a single too-fast step is a jump: a new part.
    spike = (into > settings.max_speed) & (out_of > settings.max_speed)
    samples = source.reject(
        samples, spike, f"moves faster than ingest.max_speed={settings.max_speed:g} m/s"
    )
    into, _ = _step_speeds(samples)
    steps = _frame_steps(samples)
    median_step = steps.median()
    max_step = settings.gap_factor * (median_step if np.isfinite(median_step) else 1.0)
    breaks = (steps > max_step).to_numpy() | (into > settings.max_speed)
    samples["raw_id"] = split_at(samples, breaks)
    resampled, too_short = _resample(samples, settings)
    return resampled, int(breaks.sum()), too_short


def _derivatives(
    position: np.ndarray, dt: float, window: int, order: int
) -> tuple[np.ndarray, np.ndarray]:
    n = len(position)
    usable = min(window, n if n % 2 else n - 1)
    if usable <= order:
        velocity = np.gradient(position, dt) if n > 1 else np.zeros(n)
        return velocity, (np.gradient(velocity, dt) if n > 1 else np.zeros(n))
    velocity = savgol_filter(position, usable, order, deriv=1, delta=dt)
    acceleration = savgol_filter(position, usable, order, deriv=2, delta=dt)
    return velocity, acceleration


def _resample(samples: pd.DataFrame, settings: IngestSettings) -> tuple[pd.DataFrame, dict]:
    """Every track on the grid k·dt; tracks without a grid point inside them are listed (id → rows)."""
    dt = settings.dt
    parts, too_short = [], {}
    for track_id, track in samples.groupby("raw_id", sort=False):
        t = track["t_source"].to_numpy()
        k = np.arange(np.ceil(t[0] / dt - 1e-9), np.floor(t[-1] / dt + 1e-9) + 1).astype(np.int64)
        if len(k) == 0:
            too_short[str(track_id)] = len(track)
            continue
        grid = k * dt
        x = np.interp(grid, t, track["x"].to_numpy())
        y = np.interp(grid, t, track["y"].to_numpy())
        vx, ax = _derivatives(x, dt, settings.savgol_window, settings.savgol_order)
        vy, ay = _derivatives(y, dt, settings.savgol_window, settings.savgol_order)
        parts.append(
            pd.DataFrame(
                {
                    "track_id": track_id,
                    "frame": k,
                    "t": grid,
                    "x": x,
                    "y": y,
                    "vx": vx,
                    "vy": vy,
                    "ax": ax,
                    "ay": ay,
                    "_rows": len(track),
                }
            )
        )
    return (pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()), too_short


def ingest_recordings(
    recordings: Mapping[str, Callable[[], str]],
    settings: IngestSettings | None = None,
    *,
    intersections: Mapping[str, Mapping] | None = None,
    suffix: str = "Ped_smoothed_tracks.csv",
) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """Read every recording into ``tracks`` (docs/method.md §8) and a quarantine table.

    Returns (tracks, quarantine, report). Per recording the report counts the rows read (non-blank
    lines after the header), kept, quarantined, and in tracks dropped whole (xy: too short to
    resample, listed by id), plus samples, tracks and splits; recordings without a pedestrian row
    are listed. rows_in = rows_kept + rows_quarantined + rows in dropped tracks, per recording.
    """
    settings = settings or IngestSettings()
    parse = parse_sind if settings.raw_format == "sind" else parse_xy
    quarantine = Quarantine(strict=settings.strict)
    parts, per_recording, dropped = [], {}, {}
    for recording, read in recordings.items():
        source = Source(recording, f"{recording}/{suffix}" if suffix else recording, quarantine)
        entries_before = len(quarantine.parts)
        try:
            samples, splits, too_short = parse(read(), source, settings)
        except (OSError, UnicodeDecodeError) as error:
            source.reject_file(f"unreadable: {error}")
            samples, splits, too_short = pd.DataFrame(), 0, {}
        new_entries = quarantine.parts[entries_before:]
        rows_quarantined = source.rows_in if source.whole_file else sum(map(len, new_entries))
        ids = {raw: f"{recording}/{raw}" for raw in too_short}
        dropped.update({ids[raw]: rows for raw, rows in too_short.items()})
        rows_kept = (
            int(samples.drop_duplicates("track_id")["_rows"].sum())
            if "_rows" in samples
            else len(samples)
        )
        per_recording[recording] = {
            "rows_in": source.rows_in,
            "rows_kept": rows_kept,
            "rows_quarantined": rows_quarantined,
            "rows_in_dropped_tracks": int(sum(too_short.values())),
            "samples": len(samples),
            "tracks": int(samples["track_id"].nunique()) if len(samples) else 0,
            "gap_splits": splits,
            "file_quarantined": source.whole_file,
            "dropped_tracks": sorted(ids.values()),
        }
        if len(samples):
            samples = samples.assign(
                intersection=intersection_of(recording, intersections),
                recording=recording,
                track_id=recording + "/" + samples["track_id"],
                frame=samples["frame"].astype(np.int64),
            )
            parts.append(samples[list(TRACK_COLUMNS)])
        elif not source.whole_file:
            logger.warning(
                "%s: no pedestrian row to keep (%d rows read)", recording, source.rows_in
            )
        logger.info(
            "ingested %s: %d of %d rows kept, %d quarantined, %d tracks, %d gap splits",
            recording,
            rows_kept,
            source.rows_in,
            rows_quarantined,
            per_recording[recording]["tracks"],
            splits,
        )
    table = quarantine.table()
    if len(table):
        logger.warning(
            "quarantined %d rows/files (%s)",
            len(table),
            ", ".join(f"{r}: {n}" for r, n in table["reason"].value_counts().items()),
        )
    tracks = (
        pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=list(TRACK_COLUMNS))
    )
    if tracks.empty:
        raise InputDataError(
            f"no valid sample in any of the {len(per_recording)} recording(s); see the "
            "quarantine table:\n" + table.head(20).to_string(index=False)
        )
    totals = {
        key: sum(r[key] for r in per_recording.values())
        for key in ("rows_in", "rows_kept", "rows_quarantined", "rows_in_dropped_tracks")
    }
    report = {
        **totals,
        "recordings_without_pedestrians": sorted(
            r
            for r, counts in per_recording.items()
            if counts["rows_kept"] == 0 and not counts["file_quarantined"]
        ),
        "dropped_tracks": dropped,
        "recordings": per_recording,
    }
    return tracks.reset_index(drop=True), table, report
