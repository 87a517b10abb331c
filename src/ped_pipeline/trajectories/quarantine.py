"""The quarantine: bad rows and files are set aside with their file, line number and reason, never
lost (``strict``: the first one stops the run), and the row checks both formats share (numbers,
plausible bounds, duplicates and time reversals)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from ped_pipeline.errors import UserError

if TYPE_CHECKING:  # ingest imports this module
    from .ingest import IngestSettings

QUARANTINE_COLUMNS = ("recording", "file", "row", "reason")


class InputDataError(UserError, ValueError):
    """Bad input met with ``strict=true``, or no valid sample at all: names the file and row."""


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


def numeric_rows(rows: pd.DataFrame, columns: tuple[str, ...], source: Source) -> pd.DataFrame:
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


def plausible_rows(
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


def drop_duplicates_and_time_reversals(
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
