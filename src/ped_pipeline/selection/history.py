"""History chunks for data-driven reachability (docs/method.md §8).

History = the chunks of train and validation tracks (or, in cross-validation, of every track outside
the fold). Candidates are full chunks. What a selected chunk contributes depends on ``history``:

* ``matched`` (the paper): the chunk itself, rows 0..49;
* ``continuation``: the 50 rows that start at the chunk's last row (row 49 of chunk j, then rows
  0..48 of chunk j+1): what followed a similar past. A chunk with fewer rows after it is no
  candidate (counted).

The reachability core translates chunks to p₀ (``frame: relative``); rotation is done here
(:func:`rotate_about_start`) with headings from :func:`heading`, and so is the input anchor
(:func:`anchor_on_pedestrian`, ``input_anchor: pedestrian``; docs/calibration.md).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numba
import numpy as np
import pandas as pd
import shapely

from ped_pipeline.trajectories import chunk_tensor

HISTORY_MODES = ("matched", "continuation")
INPUT_ANCHORS = ("history", "pedestrian")
INPUT_DEFINITIONS = ("finite_difference", "measured")
HEADING_ROWS = 5
MIN_HEADING_SPEED = 0.2  # m/s


@dataclass(frozen=True)
class HistoryBank:
    """The full chunks of a set of history tracks as arrays (rows in chunk order).

    Attributes:
        chunk_id, track_id, intersection: (M,) identifiers.
        matched: (M, 50, 6) the chunk's own rows (x, y, vx, vy, ax, ay).
        continuation: (M, 50, 6) row 49 of the chunk and rows 0..48 of the next one (NaN where
            ``has_continuation`` is False).
        has_continuation: (M,) whether the next chunk of the same track has ≥ 49 real rows.
        lines: (M,) shapely LineStrings of the matched chunks' positions (for location filters).
        bounds: (M, 4) their bounding boxes (xmin, ymin, xmax, ymax).
        label: (M,) oracle labels, or None.
    """

    chunk_id: np.ndarray
    track_id: np.ndarray
    intersection: np.ndarray
    matched: np.ndarray
    continuation: np.ndarray
    has_continuation: np.ndarray
    lines: np.ndarray
    bounds: np.ndarray
    label: np.ndarray | None = None
    _by_intersection: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        # C-contiguous and writeable, once: the compiled read-and-turn (:meth:`history`) then has
        # one compiled version, the one ``load_compiled`` loads (a predictor's bank is a view)
        for name in ("matched", "continuation"):
            value = np.require(getattr(self, name), np.float64, ["C", "W"])
            object.__setattr__(self, name, value)

    @classmethod
    def from_chunks(
        cls,
        chunks: pd.DataFrame,
        history_tracks: Iterable[str] | None = None,
        labels: pd.Series | None = None,
    ) -> HistoryBank:
        """Bank of the full chunks of ``history_tracks`` (all tracks when None).

        ``labels``: optional oracle label per chunk id.
        """
        data = chunks
        if history_tracks is not None:
            data = data[data["track_id"].isin(list(history_tracks))]
        if data.empty:
            return cls.empty()
        data = data.sort_values(["track_id", "chunk_index", "step"], kind="stable")
        ids, values, padding = chunk_tensor(data)
        length = values.shape[1]
        meta = data.iloc[::length]
        track = meta["track_id"].to_numpy()
        index = meta["chunk_index"].to_numpy()
        full = ~padding.any(axis=1)
        nxt = np.r_[np.arange(1, len(ids)), 0]
        follows = (
            (track[nxt] == track) & (index[nxt] == index + 1) & (np.arange(len(ids)) < len(ids) - 1)
        )
        has_cont = full & follows & ~padding[nxt, : length - 1].any(axis=1)
        cont = np.full_like(values, np.nan)
        cont[has_cont, 0] = values[has_cont, length - 1]
        cont[has_cont, 1:] = values[nxt[has_cont], : length - 1]
        keep = np.flatnonzero(full)
        pos = values[keep, :, :2]
        lines = shapely.linestrings(
            pos.reshape(-1, 2), indices=np.repeat(np.arange(len(keep)), length)
        )
        bounds = np.column_stack(
            [pos[..., 0].min(1), pos[..., 1].min(1), pos[..., 0].max(1), pos[..., 1].max(1)]
        )
        label = None
        if labels is not None:
            label = labels.reindex(ids[keep]).fillna("unlabeled").to_numpy(dtype=object)
        return cls(
            chunk_id=ids[keep],
            track_id=track[keep],
            intersection=meta["intersection"].to_numpy()[keep],
            matched=values[keep],
            continuation=cont[keep],
            has_continuation=has_cont[keep],
            lines=lines,
            bounds=bounds,
            label=label,
        )

    @classmethod
    def empty(cls) -> HistoryBank:
        z = np.zeros((0, 50, 6))
        return cls(
            np.array([], dtype=object),
            np.array([], dtype=object),
            np.array([], dtype=object),
            z,
            z.copy(),
            np.zeros(0, bool),
            np.array([], dtype=object),
            np.zeros((0, 4)),
        )

    def __len__(self) -> int:
        return len(self.chunk_id)

    def subset(self, index: np.ndarray) -> HistoryBank:
        """The bank restricted to ``index`` (integer positions or a boolean mask)."""
        return HistoryBank(
            self.chunk_id[index],
            self.track_id[index],
            self.intersection[index],
            self.matched[index],
            self.continuation[index],
            self.has_continuation[index],
            self.lines[index],
            self.bounds[index],
            None if self.label is None else self.label[index],
        )

    def of_intersection(self, intersection: str) -> np.ndarray:
        """Positions of the chunks of ``intersection`` (cached for the bank's own intersections
        only: a server asked about ever new names must not grow)."""
        if intersection not in self._by_intersection:
            found = np.flatnonzero(self.intersection == intersection)
            if not len(found):
                return found
            self._by_intersection[intersection] = found
        return self._by_intersection[intersection]

    def history(
        self, index: np.ndarray, mode: str, angles: np.ndarray | None = None
    ) -> tuple[np.ndarray, int]:
        """(K, 50, 4) x, y, vx, vy of the selected chunks for ``mode``, and how many were dropped
        (``continuation``: chunks without 49 rows after them). With ``angles`` (one per chunk
        kept), each chunk rotated about its row 0 as :func:`rotate_about_start` rotates it, read
        from the bank in the same pass."""
        if mode not in HISTORY_MODES:
            raise ValueError(f"history must be one of {HISTORY_MODES}, got {mode!r}")
        index = np.asarray(index, dtype=np.int64)
        source = self.matched
        if mode == "continuation":
            source, kept = self.continuation, index[self.has_continuation[index]]
            index, dropped = kept, int(len(index) - len(kept))
        else:
            dropped = 0
        if angles is None:
            return source[index, :, :4], dropped
        return _rotated(source, index, 4, *_cos_sin(angles)), dropped


def heading(
    values: np.ndarray,
    rows: int = HEADING_ROWS,
    at: str = "end",
    min_speed: float = MIN_HEADING_SPEED,
) -> np.ndarray:
    """Heading (rad) = direction of the mean measured velocity over the last (or first) ``rows``
    rows; NaN where that mean speed is below ``min_speed`` (docs/method.md §8).

    ``values``: (..., L, ≥4) with vx, vy in columns 2, 3. ``at``: ``"end"`` or ``"start"``.
    """
    v = values[..., -rows:, 2:4] if at == "end" else values[..., :rows, 2:4]
    mean = v.mean(axis=-2)
    angle = np.arctan2(mean[..., 1], mean[..., 0])
    return np.where(np.hypot(mean[..., 0], mean[..., 1]) >= min_speed, angle, np.nan)


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [−π, π)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def rotate_about_start(history: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Each chunk (K, L, ≥4) rotated about its row 0 by ``angles`` (K,) (positions, and every
    further (x, y) column pair such as velocities and accelerations, rotated alike).

    Use with angle = pedestrian heading − heading of the chunk it was matched by; a NaN angle
    (no heading) leaves the chunk unrotated.
    """
    h = np.require(history, np.float64, ["C", "W"])  # one compiled version serves all
    return _rotated(h, np.arange(len(h)), h.shape[2], *_cos_sin(angles))


def _cos_sin(angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.nan_to_num(np.asarray(angles, dtype=np.float64), nan=0.0)  # NaN: unrotated
    return np.cos(a), np.sin(a)


@numba.njit(cache=True)
def _rotated(
    source: np.ndarray, rows: np.ndarray, columns: int, cos: np.ndarray, sin: np.ndarray
) -> np.ndarray:
    """The chunks ``source[rows, :, :columns]`` rotated about their row 0 by their cos and sin
    (:func:`rotate_about_start`), gathered and turned in one compiled pass (a frame turns every
    selected chunk of every pedestrian)."""
    length = source.shape[1]
    out = np.empty((len(rows), length, columns))
    for i in range(len(rows)):
        chunk, c, s = source[rows[i]], cos[i], sin[i]
        for row in range(length):
            for j in range(0, columns - 1, 2):
                ox, oy = (chunk[0, 0], chunk[0, 1]) if j == 0 else (0.0, 0.0)
                x, y = chunk[row, j] - ox, chunk[row, j + 1] - oy
                out[i, row, j] = c * x - s * y + ox
                out[i, row, j + 1] = s * x + c * y + oy
            if columns % 2:  # an unpaired last column stays
                out[i, row, columns - 1] = chunk[row, columns - 1]
    return out


def anchor_on_pedestrian(
    history: np.ndarray, v0: np.ndarray, *, input_definition: str, dt: float
) -> np.ndarray:
    """Each chunk (K, L, ≥4) re-anchored on the pedestrian's velocity v₀ (``input_anchor:
    pedestrian``): its inputs become u_i[k] − u_i[0] + v₀, so the history contributes how
    velocities change and the pedestrian its current velocity.

    A Galilean change of each chunk by δ_i = v₀ − u_i[0]: row k's position moves by k·dt·δ_i and
    its velocity by δ_i (accelerations and row 0 stay), so positions and inputs stay consistent
    (x₊ = x + dt·u for finite-difference inputs). ``input_definition`` says what u is, as in
    :class:`~ped_pipeline.reachability.ReachabilityOptions`: ``finite_difference`` (u_i[0] =
    (x_i[1] − x_i[0]) / dt) or ``measured`` (u_i[0] = v_i[0]). Apply after
    :func:`rotate_about_start`: the turned differences are kept and v₀ stays the pedestrian's.

    Args:
        history: (K, L, ≥4) x, y, vx, vy (, ax, ay) per row, as given to the reachability core.
        v0: (2,) the pedestrian's velocity at p₀ (measured, or
            :func:`~ped_pipeline.selection.physics.causal_velocity`).
        input_definition: ``finite_difference`` | ``measured``.
        dt: sample period, s.
    """
    if input_definition not in INPUT_DEFINITIONS:
        raise ValueError(
            f"input_definition must be one of {INPUT_DEFINITIONS}, got {input_definition!r}"
        )
    h = np.require(history, np.float64, ["C", "W"])  # one compiled version serves all
    if input_definition == "finite_difference":
        first = (h[:, 1, :2] - h[:, 0, :2]) / dt
    else:
        first = h[:, 0, 2:4]
    shift = np.asarray(v0, dtype=np.float64)[None, :] - first  # δ_i, (K, 2)
    return _anchored(h, shift, np.arange(h.shape[1], dtype=np.float64) * dt)


def load_compiled() -> None:
    """Load the compiled code of :func:`rotate_about_start` and :func:`anchor_on_pedestrian`
    now, on a tiny history (else the first frame of a process pays it; numba's cache)."""
    tiny = np.zeros((1, 2, 4))
    anchor_on_pedestrian(
        rotate_about_start(tiny, np.zeros(1)), np.zeros(2), input_definition="measured", dt=1.0
    )


@numba.njit(cache=True)
def _anchored(history: np.ndarray, shift: np.ndarray, times: np.ndarray) -> np.ndarray:
    """:func:`anchor_on_pedestrian` with each chunk's δ_i (K, 2) and each row's k·dt, in one
    compiled pass: positions + k·dt·δ_i, velocities + δ_i."""
    out = history.copy()
    for i in range(history.shape[0]):
        for row in range(history.shape[1]):
            for a in range(2):
                out[i, row, a] += times[row] * shift[i, a]
                out[i, row, 2 + a] += shift[i, a]
    return out
