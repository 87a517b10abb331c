"""ETH/UCY raw files (``frame ped x y``, whitespace or tab separated, no header; the Social-STGCNN
repository's ``datasets/raw/all_data``): annotated every 10 frames of 25 fps video, so every row
lies on the grid t = k·dt (dt = 0.4 s) and is kept as it is, without resampling.

Velocities and accelerations are backward differences of the positions (causal: a row's values use
no later row); a track's first rows, which have no past, repeat the first difference. A missing grid
step (a frame gap) or a step faster than ``ingest.max_speed`` splits the track into parts; bad rows
are quarantined as in the other formats (docs/ethucy.md).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from .quarantine import Source, drop_duplicates_and_time_reversals, numeric_rows, plausible_rows
from .tokenise import field_table, numbered_lines
from .track_ids import split_at
from .validators import SettingsError
from .xy import reject_spikes

if TYPE_CHECKING:  # ingest imports this module
    from .ingest import IngestSettings

COLUMNS = ["frame", "raw_id", "x", "y"]
GRID_TOLERANCE = 1e-6  # of a grid step: a frame time this close to k·dt is on the grid


def parse_ethucy(
    text: str, source: Source, settings: IngestSettings
) -> tuple[pd.DataFrame, int, dict]:
    """One ETH/UCY file → its samples (raw track id, frame, t, x, y, vx, vy, ax, ay), the number
    of splits at gaps and jumps, and (always empty: no row needs resampling) the dropped tracks.

    t = frame / ``frame_rate`` must lie on the grid k·``dt``; a row off it is quarantined, and a
    file with most rows off it stops the run naming both parameters.
    """
    lines, texts = numbered_lines(text)
    source.rows_in = len(texts)
    if not texts:
        source.reject_file("empty file")
        return pd.DataFrame(), 0, {}
    width = np.array([len(t.split()) for t in texts], dtype=np.int64)
    wrong = width != len(COLUMNS)
    source.reject(
        pd.DataFrame({"_line": lines}),
        wrong,
        lambda where: [f"{w} fields, expected 4 (frame ped x y)" for w in width[where]],
    )
    good = [t for t, w in zip(texts, wrong, strict=True) if not w]
    rows = field_table(good, lines[~wrong], COLUMNS, False, source)
    samples = numeric_rows(rows, ("frame", "raw_id", "x", "y"), source)
    ids = samples["raw_id"].to_numpy(dtype=float)
    samples = source.reject(
        samples,
        ids != np.round(ids),
        lambda where: [f"fractional ped id {i:g}" for i in ids[where]],
    )
    samples = samples.assign(raw_id=samples["raw_id"].astype(np.int64).astype(str))
    samples = plausible_rows(samples, "frame", settings, source)
    if samples.empty:
        return pd.DataFrame(), 0, {}
    samples = _on_grid(samples, settings, source)
    samples = drop_duplicates_and_time_reversals(samples, "frame", source)
    samples["t_source"] = samples["grid"] * settings.dt
    samples, into = reject_spikes(samples, settings, source)
    grid_step = samples.groupby("raw_id", sort=False)["grid"].diff()
    _check_grid_step(grid_step, settings, source.file)
    breaks = (grid_step > 1).to_numpy() | (into > settings.max_speed)
    samples["raw_id"] = split_at(samples, breaks)
    return _with_derivatives(samples, settings.dt), int(breaks.sum()), {}


def _on_grid(samples: pd.DataFrame, settings: IngestSettings, source: Source) -> pd.DataFrame:
    """The samples with their grid index k (t = k·dt); rows between grid points quarantined."""
    position = samples["frame"].to_numpy(dtype=float) / settings.frame_rate / settings.dt
    grid = np.round(position)
    off = np.abs(position - grid) > GRID_TOLERANCE
    if off.mean() > 0.5:
        raise SettingsError(
            f"{source.file}: frame_rate={settings.frame_rate:g} and dt={settings.dt:g} put "
            f"{off.mean():.0%} of its frames between the grid points k·dt; ETH/UCY: frame_rate "
            "25 (frames per second of the frame numbers), dt 0.4"
        )
    samples = samples.assign(grid=grid.astype(np.int64))
    return source.reject(
        samples,
        off,
        f"frame not on the grid k·dt (frame_rate={settings.frame_rate:g}, dt={settings.dt:g})",
    )


def _check_grid_step(grid_step: pd.Series, settings: IngestSettings, file: str) -> None:
    """A pedestrian's rows are one grid step apart; if most are not, ``frame_rate`` or ``dt`` is
    wrong (``frame_rate=2.5``, the annotation rate, for frame numbers of 25 fps video): every row
    would be a track of its own."""
    median = grid_step.median()
    if np.isfinite(median) and median > 1:
        raise SettingsError(
            f"{file}: frame_rate={settings.frame_rate:g} and dt={settings.dt:g} put a pedestrian's "
            f"consecutive rows {median:g} grid steps apart (median): set frame_rate to the frames "
            "per second of the frame numbers (ETH/UCY: 25) and dt to the annotation period (0.4)"
        )


def _with_derivatives(samples: pd.DataFrame, dt: float) -> pd.DataFrame:
    """vx, vy, ax, ay as backward differences per track part; a part's first rows take the
    first difference it has (0 for a part too short for one)."""
    samples = samples.sort_values(["raw_id", "grid"], kind="stable").reset_index(drop=True)
    part = samples.groupby("raw_id", sort=False)
    out = pd.DataFrame(
        {
            "track_id": samples["raw_id"],
            "frame": samples["frame"].astype(np.int64),
            "t": samples["t_source"],
            "x": samples["x"],
            "y": samples["y"],
        }
    )
    for axis in ("x", "y"):
        velocity = part[axis].diff() / dt
        velocity = velocity.groupby(samples["raw_id"], sort=False).bfill().fillna(0.0)
        acceleration = velocity.groupby(samples["raw_id"], sort=False).diff() / dt
        # The first two rows of a part have no velocity change behind them: take the first one.
        acceleration = acceleration.where(part.cumcount() >= 2)
        acceleration = acceleration.groupby(samples["raw_id"], sort=False).bfill().fillna(0.0)
        out[f"v{axis}"] = velocity.to_numpy()
        out[f"a{axis}"] = acceleration.to_numpy()
    return out
