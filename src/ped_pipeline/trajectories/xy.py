"""Plain ``xy`` text files (frame, agent id, x, y): rows quarantined as SinD's are, tracks split at
gaps and jumps, resampled onto the grid k·dt; velocities and accelerations by the ingest's causal
filter (``ingest.kinematics: causal``) or, with ``dataset``, a centred Savitzky–Golay filter here."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from scipy.signal import savgol_filter

from .quarantine import Source, drop_duplicates_and_time_reversals, numeric_rows, plausible_rows
from .tokenise import field_table, line_fields, numbered_lines
from .track_ids import frame_steps, split_at
from .validators import SettingsError

if TYPE_CHECKING:  # ingest imports this module
    from .ingest import IngestSettings


def _looks_numeric(fields_: list[str]) -> bool:
    return bool(fields_) and all(pd.notna(pd.to_numeric(f, errors="coerce")) for f in fields_)


def _step_speeds(samples: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Speed (m/s) from each row's predecessor in its track, and to its successor (NaN at ends)."""
    by_track = samples.groupby("raw_id", sort=False)
    into = np.hypot(by_track["x"].diff(), by_track["y"].diff()) / by_track["t_source"].diff()
    out_of = into.groupby(samples["raw_id"], sort=False).shift(-1)
    return into.to_numpy(dtype=float), out_of.to_numpy(dtype=float)


def reject_spikes(
    samples: pd.DataFrame, settings: IngestSettings, source: Source
) -> tuple[pd.DataFrame, np.ndarray]:
    """After the frame-rate check, the rows reached and left faster than ``ingest.max_speed``
    quarantined (spikes; a single too-fast step is a jump, split by the caller): the rows kept and
    each one's speed from the row before."""
    into, out_of = _step_speeds(samples)
    _check_xy_frame_rate(into, settings, source.file)
    spike = (into > settings.max_speed) & (out_of > settings.max_speed)
    samples = source.reject(
        samples, spike, f"moves faster than ingest.max_speed={settings.max_speed:g} m/s"
    )
    into, _ = _step_speeds(samples)
    return samples, into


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
    faster than ``max_speed``; with ``kinematics: dataset`` differentiated with a centred
    Savitzky–Golay filter (which uses the next rows), else the ingest derives vx … ay causally from
    the positions returned. Returns the samples, the splits and the tracks too short to resample (id → rows).
    """
    lines, texts = numbered_lines(text)
    if not texts:
        source.reject_file("empty file")
        return pd.DataFrame(), 0, {}
    comma = "," in texts[0]
    first = line_fields(texts[0], comma)
    header = not _looks_numeric(first)
    source.rows_in = len(texts) - int(header)
    if len(first) < 4:
        source.reject_file(
            f"missing columns: expected frame, agent id, x, y; found {len(first)} column(s)"
        )
        return pd.DataFrame(), 0, {}
    names = ["frame", "raw_id", "x", "y", *(f"_extra{i}" for i in range(len(first) - 4))]
    start = int(header)
    rows = field_table(texts[start:], lines[start:], names, comma, source)
    rows = rows[["frame", "raw_id", "x", "y", "_line"]].assign(raw_id=rows["raw_id"].str.strip())
    samples = numeric_rows(rows, ("frame", "x", "y"), source)
    samples = plausible_rows(samples, "frame", settings, source)
    if samples.empty:
        return pd.DataFrame(), 0, {}
    samples = drop_duplicates_and_time_reversals(samples, "frame", source)
    samples["t_source"] = samples["frame"] / settings.frame_rate
    samples, into = reject_spikes(samples, settings, source)
    steps = frame_steps(samples)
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
        part = {"track_id": track_id, "frame": k, "t": grid, "x": x, "y": y}
        if settings.kinematics == "dataset":
            vx, ax = _derivatives(x, dt, settings.savgol_window, settings.savgol_order)
            vy, ay = _derivatives(y, dt, settings.savgol_window, settings.savgol_order)
            part |= {"vx": vx, "vy": vy, "ax": ax, "ay": ay}
        parts.append(pd.DataFrame(part | {"_rows": len(track)}))
    return (pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()), too_short
