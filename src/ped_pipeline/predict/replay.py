"""Replay a recording through the predictor, tick by tick at 10 Hz (docs/predict.md, "Replay").

At every tick of the recording's 10 Hz grid between ``start_s`` and ``end_s``, every pedestrian
visible at that tick is predicted from its own past only: the window of its last samples up to
and including the tick (the 50 samples of an observed chunk, fewer where it has less past). One
call predicts the whole tick (:func:`_predict_tick`); its wall-clock and CPU time are the tick's
latency, against the 10 Hz budget of 100 ms. Paced (``realtime``), a tick starts no earlier than
its time in the recording; otherwise ticks run back to back.

What comes out (:class:`Replay`): the per-tick latency table and its summary (p50 / p95 / max,
ticks over the budget, deadline fallbacks), and the answers, drawn over the intersection's
regions as an interactive plotly figure with a time slider (:func:`replay_figure`) and as a GIF
(:func:`replay_gif`, matplotlib frames, Pillow). No Kedro here: the ``replay`` pipeline and
``ped-pipeline replay`` both call :func:`replay_recording`.
"""

from __future__ import annotations

import io
import json
import math
import os
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import pandas as pd
from pydantic import Field

from ped_pipeline.parameter_model import section
from ped_pipeline.trajectories import DT, FEATURES, IngestSettings

from .observed import OBSERVED, PredictInputError, read_tracks
from .result import MethodPrediction

if TYPE_CHECKING:
    from plotly.graph_objects import Figure as PlotlyFigure

    from .predictor import Predictor


BUDGET_MS = 100.0  # one tick at 10 Hz
SHOWN_TIMES = (1.0, 2.0, 3.0, 4.8)  # s ahead: the sets drawn, the last one bold
# Polygons of the drawings are simplified to this tolerance (m): a zonotope of order 50 has up
# to 200 corners, far finer than a map shows, and the plotly JSON would grow by them.
DRAW_TOLERANCE_M = 0.05
# Region colours of the map (evaluation's figures use the same names).
REGION_COLOURS = {
    "sidewalk": "#9ecae1",
    "crosswalk": "#fdd0a2",
    "road": "#d9d9d9",
    "intersection": "#bdbdbd",
    "gap": "#fee6ce",
}
FILES = {
    "latency": "replay_latency.csv",
    "summary": "replay_summary.json",
    "figure": "replay_figure.json",
    "html": "replay.html",
    "gif": "replay.gif",
}


@section("replay")
class ReplaySettings:
    """The ``replay:`` parameters: which recording the ``replay`` pipeline replays, and how."""

    recording: Annotated[
        str | None,
        Field(description="recording of `tracks` to replay; null: the one with most test tracks"),
    ] = None
    from_s: Annotated[
        float | None,
        Field(description="first tick (s of the recording); null: when a window first fills"),
    ] = None
    to_s: Annotated[float | None, Field(description="last tick (s); null: from_s + span_s")] = None
    span_s: Annotated[float, Field(gt=0, description="length replayed when to_s is null")] = 60.0
    methods: Annotated[
        list[str] | None, Field(description="methods per pedestrian; null: the predictor's default")
    ] = None
    level: Annotated[
        float | None,
        Field(description="calibration level of the sets; null: the run's lowest calibrated level"),
    ] = None
    realtime: Annotated[
        bool, Field(description="pace the ticks at 10 Hz (false: as fast as possible)")
    ] = False
    budget_ms: Annotated[float, Field(gt=0, description="a tick's latency budget")] = BUDGET_MS
    threads: Annotated[
        int | None,
        Field(ge=1, description="torch threads while replaying (1: one core); null: as set"),
    ] = 1


@dataclass(frozen=True)
class Replay:
    """A replayed span.

    Attributes:
        intersection: where the recording was made (the regions drawn).
        regions: that intersection's regions (GeoJSON FeatureCollection) or None.
        latency: one row per tick: ``tick``, ``t`` (s), ``pedestrians`` (visible), ``predicted``
            (answered with the method's sets), ``short_past`` (less past than a window:
            answered with the calibrated box, flagged), ``wall_ms``, ``cpu_ms``, ``over_budget``,
            ``deadline_fallbacks``, ``late_start_ms`` (paced only: how late the tick began).
        frames: per tick, the visible pedestrians' past rows (``pedestrian t x y vx vy ax ay``).
        answers: per tick, the answers of :func:`_predict_tick`.
        settings: what was replayed (methods, level, span, pacing, budget).
    """

    intersection: str
    regions: Mapping[str, Any] | None
    latency: pd.DataFrame
    frames: list[pd.DataFrame]
    answers: list[list[MethodPrediction]]
    settings: dict[str, Any]

    def summary(self) -> dict[str, Any]:
        """p50 / p95 / max latency over the ticks with pedestrians, ticks over the budget,
        deadline fallbacks, and what was replayed."""
        table = self.latency
        busy = table[table["pedestrians"] > 0]
        out = {
            **self.settings,
            "intersection": self.intersection,
            "ticks": int(len(table)),
            "ticks_with_pedestrians": int(len(busy)),
            "pedestrians_max": int(table["pedestrians"].max()) if len(table) else 0,
            "predicted": int(table["predicted"].sum()),
            "short_past": int(table["short_past"].sum()),
            "over_budget": int(table["over_budget"].sum()),
            "deadline_fallbacks": int(table["deadline_fallbacks"].sum()),
            "load_average": list(os.getloadavg()),
        }
        for column in ("wall_ms", "cpu_ms"):
            values = busy[column].to_numpy(dtype=float)
            for name, q in (("p50", 50), ("p95", 95)):
                out[f"{column}_{name}"] = (
                    round(float(np.percentile(values, q)), 2) if len(values) else None
                )
            out[f"{column}_max"] = round(float(values.max()), 2) if len(values) else None
        return out


# ---------------------------------------------------------------------------- reading
def read_recording(
    path: str | Path,
    *,
    raw_format: str | None = None,
    frame_rate: float = 10.0,
    settings: IngestSettings | None = None,
) -> pd.DataFrame:
    """A recording's tracks at dt, read as the run read its recordings (:func:`.observed.read_tracks`;
    ``settings``: the predictor's ``ingest``)."""
    tracks = read_tracks(path, raw_format=raw_format, frame_rate=frame_rate, settings=settings)
    if tracks.empty:
        raise PredictInputError(f"{path}: no pedestrian track")
    return tracks


def busiest_test_recording(tracks: pd.DataFrame, track_split: pd.DataFrame) -> str:
    """The recording of ``tracks`` with the most test tracks (ties: the first by name)."""
    test = track_split.loc[track_split["split"] == "test", "track_id"]
    counts = tracks.loc[tracks["track_id"].isin(test)].groupby("recording")["track_id"].nunique()
    if counts.empty:
        return str(sorted(tracks["recording"].unique())[0])
    return str(counts.sort_index().idxmax())


# ---------------------------------------------------------------------------- the ticks
@dataclass(frozen=True)
class _Timeline:
    """The recording's rows in track order with what the windows need, computed once."""

    pedestrian: np.ndarray  # (N,) str
    grid: np.ndarray  # (N,) int: the 10 Hz tick of each row (round(t / dt))
    past: np.ndarray  # (N,) int: rows of the same contiguous run before this one
    values: np.ndarray  # (N, 7): t x y vx vy ax ay

    @classmethod
    def of(cls, tracks: pd.DataFrame) -> _Timeline:
        ordered = tracks.sort_values(["track_id", "t"], kind="stable")
        grid = np.rint(ordered["t"].to_numpy(dtype=float) / DT).astype(np.int64)
        track = ordered["track_id"].to_numpy()
        # a new run where the track changes or a tick is missing: a window never spans a gap
        starts = np.r_[True, (track[1:] != track[:-1]) | (np.diff(grid) != 1)]
        first = np.maximum.accumulate(np.where(starts, np.arange(len(grid)), 0))
        return cls(
            pedestrian=np.array([str(t).rsplit("/", maxsplit=1)[-1] for t in pd.unique(track)])[
                pd.factorize(track)[0]
            ],
            grid=grid,
            past=np.arange(len(grid)) - first,
            values=ordered[["t", *FEATURES]].to_numpy(dtype=np.float64),
        )

    def first_window_s(self) -> float:
        """When the first pedestrian has a full window (s)."""
        full = self.past >= OBSERVED - 1
        if not full.any():
            return float(self.grid.min() * DT)
        return float(self.grid[full].min() * DT)

    def frames(self, first: int, last: int) -> list[pd.DataFrame]:
        """Per tick ``first … last``: the past rows (``pedestrian t x y vx vy ax ay``) of every
        pedestrian with a sample at that tick, its last ``OBSERVED`` at most, oldest first."""
        at = np.flatnonzero((self.grid >= first) & (self.grid <= last))
        at = at[np.argsort(self.grid[at], kind="stable")]
        lengths = np.minimum(self.past[at], OBSERVED - 1) + 1
        # every window's rows at once: row r's window is r - length + 1 … r
        offsets = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
        rows = np.repeat(at - lengths + 1, lengths) + offsets
        table = pd.DataFrame(self.values[rows], columns=["t", *FEATURES])
        table.insert(0, "pedestrian", self.pedestrian[rows])
        ticks = np.repeat(self.grid[at], lengths)
        bounds = np.searchsorted(ticks, np.arange(first, last + 2))
        return [
            table.iloc[bounds[k] : bounds[k + 1]].reset_index(drop=True)
            for k in range(last - first + 1)
        ]


def _predict_tick(
    predictor: Predictor,
    frame: pd.DataFrame,
    *,
    intersection: str,
    methods: Sequence[str] | None,
    level: float | None,
    deadline_ms: float | None,
) -> list[MethodPrediction]:
    """One tick's prediction, the one call whose time is the tick's latency: every pedestrian of
    ``frame`` in one :meth:`Predictor.predict_frame` (less past than a window: the calibrated box,
    flagged ``short_past``; not reached by ``deadline_ms``: the box, flagged ``deadline``)."""
    if frame.empty:
        return []
    return predictor.predict_frame(
        frame, intersection=intersection, methods=methods, level=level, deadline_ms=deadline_ms
    )


def _span(timeline: _Timeline, start_s: float | None, end_s: float | None, span_s: float):
    start = timeline.first_window_s() if start_s is None else float(start_s)
    end = start + span_s if end_s is None else float(end_s)
    first, last = math.ceil(start / DT - 1e-9), math.floor(end / DT + 1e-9)
    lo, hi = timeline.grid.min(), timeline.grid.max()
    if last < first or last < lo or first > hi:
        raise PredictInputError(
            f"replay span {start:g}…{end:g} s holds no tick of the recording "
            f"({lo * DT:.1f}…{hi * DT:.1f} s); give --from/--to within it"
        )
    return max(first, lo), min(last, hi)  # the recording's ticks only


def resolve_intersection(predictor: Predictor, path: str | Path | None, given: str | None) -> str:
    """The recording's intersection: ``given``, else a folder of ``path`` named as one of the
    run's intersections (``…/Changchun/…/Ped_smoothed_tracks.csv``), else the run's only one."""
    known = predictor.intersections
    if given is not None:
        if given not in known:
            raise PredictInputError(
                f"unknown intersection {given!r}; this model knows {', '.join(known) or 'none'}"
            )
        return given
    folders = Path(path).resolve().parts if path is not None else ()
    named = next((part for part in folders if part in known), None)
    if named is not None:
        return named
    if len(known) == 1:
        return known[0]
    raise PredictInputError(
        f"{path}: name the recording's intersection (--intersection); this model knows "
        + ", ".join(known)
    )


def replay_recording(
    predictor: Predictor,
    tracks: pd.DataFrame,
    *,
    intersection: str,
    start_s: float | None = None,
    end_s: float | None = None,
    span_s: float = 60.0,
    methods: Sequence[str] | None = None,
    level: float | None = None,
    realtime: bool = False,
    budget_ms: float = BUDGET_MS,
    threads: int | None = 1,
) -> Replay:
    """Replay ``tracks`` (one recording, the columns of ``tracks``) tick by tick.

    Args:
        predictor: the run's predictor.
        intersection: where the recording was made (one of ``predictor.intersections``).
        start_s, end_s: the span (s of the recording; clipped to its ticks); None: from when a
            window first fills, for ``span_s`` seconds.
        methods: as :meth:`Predictor.predict` (None: its default).
        level: a calibrated level; None: the run's lowest calibrated level (uncalibrated sets
            where the run has none).
        realtime: start each tick no earlier than its time in the recording (10 Hz).
        budget_ms: a tick over this is counted ``over_budget``.
        threads: torch's CPU threads while replaying (restored after; None: as set). One thread
            is what the latency targets are stated for, and on a shared machine two threads
            waiting for each other cost more than they gain.
    """
    with _torch_threads(threads):
        return _replay(
            predictor,
            tracks,
            intersection=intersection,
            start_s=start_s,
            end_s=end_s,
            span_s=span_s,
            methods=methods,
            level=level,
            realtime=realtime,
            budget_ms=budget_ms,
        )


@contextmanager
def _torch_threads(threads: int | None) -> Iterator[None]:
    import torch

    before = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _replay(
    predictor: Predictor,
    tracks: pd.DataFrame,
    *,
    intersection: str,
    start_s: float | None,
    end_s: float | None,
    span_s: float,
    methods: Sequence[str] | None,
    level: float | None,
    realtime: bool,
    budget_ms: float,
) -> Replay:
    from .predictor import DEFAULT_METHOD

    if level is None and predictor.levels:
        level = predictor.levels[0]
    names = list(methods) if methods else None
    timeline = _Timeline.of(tracks)
    first, last = _span(timeline, start_s, end_s, span_s)
    frames = timeline.frames(first, last)
    # One untimed call first: the first prediction of a process pays one-time costs (torch's
    # first forward, lazy imports) that a running vehicle has paid long before.
    busy = next((f for f in frames if (f.groupby("pedestrian").size() == OBSERVED).any()), None)
    if busy is not None:
        _predict_tick(
            predictor, busy, intersection=intersection, methods=names, level=level, deadline_ms=None
        )
    rows, answers = [], []
    clock = time.perf_counter()
    for k, frame in enumerate(frames):
        late = 0.0
        if realtime:
            wait = clock + k * DT - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            late = max(0.0, -wait * 1e3)
        wall, cpu = time.perf_counter(), time.process_time()
        answer = _predict_tick(
            predictor,
            frame,
            intersection=intersection,
            methods=names,
            level=level,
            deadline_ms=budget_ms,
        )
        wall_ms = (time.perf_counter() - wall) * 1e3
        cpu_ms = (time.process_time() - cpu) * 1e3
        samples = frame.groupby("pedestrian", sort=False).size()
        answered = len({a.pedestrian for a in answer if a.frame_flag is None})
        rows.append(
            {
                "tick": first + k,
                "t": round((first + k) * DT, 4),
                "pedestrians": len(samples),
                "predicted": answered,
                "short_past": int((samples < OBSERVED).sum()),
                "wall_ms": wall_ms,
                "cpu_ms": cpu_ms,
                "over_budget": wall_ms > budget_ms,
                # pedestrians predict_frame flags as not reached by its deadline
                "deadline_fallbacks": len(
                    {a.pedestrian for a in answer if a.frame_flag == "deadline"}
                ),
                "late_start_ms": late,
            }
        )
        answers.append(answer)
    latency = pd.DataFrame(rows)
    settings = {
        "methods": names or [DEFAULT_METHOD],
        "level": level,
        "from_s": round(first * DT, 4),
        "to_s": round(last * DT, 4),
        "realtime": realtime,
        "budget_ms": budget_ms,
        "warm_up": busy is not None,
        "torch_threads": _threads_now(),
    }
    return Replay(
        intersection=intersection,
        regions=predictor.regions.get(intersection),
        latency=latency,
        frames=frames,
        answers=answers,
        settings=settings,
    )


def _threads_now() -> int:
    import torch

    return torch.get_num_threads()


# ---------------------------------------------------------------------------- drawing
def _step_of(t: float, steps: int) -> int:
    return min(steps, max(1, round(t / DT)))


def _outline(vertices: np.ndarray) -> np.ndarray | None:
    """The polygon simplified for drawing (None: unbounded or degenerate)."""
    import shapely

    if len(vertices) < 3 or not np.isfinite(vertices).all():
        return None
    polygon = shapely.simplify(shapely.Polygon(vertices), DRAW_TOLERANCE_M)
    if polygon.is_empty or polygon.geom_type != "Polygon":
        return None
    return np.asarray(polygon.exterior.coords)


@dataclass(frozen=True)
class _Drawn:
    """One tick as drawn: the pasts (one polyline per pedestrian), the current positions and
    labels, and per shown time the outlines of the first method's sets."""

    t: float
    pasts: list[np.ndarray]
    positions: np.ndarray
    labels: list[str]
    sets: dict[float, list[np.ndarray]]


def _drawn(replay: Replay) -> list[_Drawn]:
    method = replay.settings["methods"][0]
    out = []
    for t, frame, answer in zip(replay.latency["t"], replay.frames, replay.answers, strict=True):
        groups = frame.groupby("pedestrian", sort=False)[["x", "y"]]
        pasts = [g.to_numpy() for _, g in groups]
        positions = np.array([p[-1] for p in pasts]).reshape(-1, 2)
        sets: dict[float, list[np.ndarray]] = {shown: [] for shown in SHOWN_TIMES}
        for a in answer:
            if a.method != method or not a.sets:
                continue
            for shown in SHOWN_TIMES:  # a union method's set: each part's outline
                for vertices in a.sets[_step_of(shown, len(a.sets)) - 1].outlines:
                    outline = _outline(vertices)
                    if outline is not None:
                        sets[shown].append(outline)
        out.append(_Drawn(float(t), pasts, positions, [str(p) for p, _ in groups], sets))
    return out


def _extent(drawn: Sequence[_Drawn], margin: float = 12.0) -> tuple[float, float, float, float]:
    """A square around every position of the span, ``margin`` metres wider."""
    points = [p for d in drawn for p in d.pasts]
    if not points:
        return (0.0, 0.0, 1.0, 1.0)
    xy = np.vstack(points)
    lo, hi = xy.min(axis=0) - margin, xy.max(axis=0) + margin
    half, centre = max(hi - lo) / 2, (lo + hi) / 2
    return (centre[0] - half, centre[1] - half, centre[0] + half, centre[1] + half)


def _joined(polylines: Sequence[np.ndarray]) -> tuple[list, list]:
    """Polylines as one trace's x and y, separated by None (plotly draws them apart)."""
    xs, ys = [], []
    for line in polylines:
        xs += [*np.round(line[:, 0], 2).tolist(), None]
        ys += [*np.round(line[:, 1], 2).tolist(), None]
    return xs, ys


def _region_outlines(regions: Mapping[str, Any] | None) -> dict[str, list[np.ndarray]]:
    from shapely.geometry import shape

    out: dict[str, list[np.ndarray]] = {}
    for feature in (regions or {}).get("features") or []:
        geometry = shape(feature["geometry"])
        kind = str((feature.get("properties") or {}).get("region", "region"))
        for polygon in getattr(geometry, "geoms", [geometry]):
            if polygon.geom_type == "Polygon":
                out.setdefault(kind, []).append(np.asarray(polygon.exterior.coords))
    return out


def _set_style(shown: float) -> tuple[float, float]:
    """(fill opacity, line width) of the sets at ``shown`` s: the last one strongest."""
    last = shown == SHOWN_TIMES[-1]
    return (0.35, 2.0) if last else (0.08 + 0.04 * SHOWN_TIMES.index(shown), 0.8)


def replay_figure(replay: Replay) -> PlotlyFigure:
    """The replay as an interactive plotly figure: the regions, and per tick (a frame of the
    time slider) every visible pedestrian's past and position, its set at 4.8 s and, lighter, at
    1, 2 and 3 s (the first method's)."""
    import plotly.graph_objects as go

    drawn = _drawn(replay)
    x0, y0, x1, y1 = _extent(drawn)
    static = []
    for kind, outlines in _region_outlines(replay.regions).items():
        xs, ys = _joined(outlines)
        static.append(
            go.Scatter(
                x=xs,
                y=ys,
                fill="toself",
                mode="none",
                fillcolor=REGION_COLOURS.get(kind, "#e0e0e0"),
                opacity=0.5,
                name=kind,
                hoverinfo="name",
            )
        )

    def moving(d: _Drawn) -> list:
        traces = []
        for shown in SHOWN_TIMES:
            xs, ys = _joined(d.sets[shown])
            opacity, width = _set_style(shown)
            traces.append(
                go.Scatter(
                    x=xs,
                    y=ys,
                    fill="toself",
                    mode="lines",
                    line={"color": "#d62728", "width": width},
                    fillcolor=f"rgba(214, 39, 40, {opacity})",
                    name=f"set at {shown:g} s",
                    hoverinfo="name",
                )
            )
        xs, ys = _joined(d.pasts)
        traces.append(
            go.Scatter(x=xs, y=ys, mode="lines", line={"color": "black", "width": 1.5}, name="past")
        )
        traces.append(
            go.Scatter(
                x=d.positions[:, 0].round(2).tolist(),
                y=d.positions[:, 1].round(2).tolist(),
                mode="markers+text",
                text=d.labels,
                textposition="top right",
                marker={"color": "black", "size": 7},
                name="pedestrian",
            )
        )
        return traces

    moving_at = list(range(len(static), len(static) + len(SHOWN_TIMES) + 2))
    frames = [go.Frame(data=moving(d), traces=moving_at, name=f"{d.t:.1f}") for d in drawn]
    steps = [
        {
            "method": "animate",
            "label": f"{d.t:.1f}",
            "args": [
                [f"{d.t:.1f}"],
                {"mode": "immediate", "frame": {"duration": 0, "redraw": False}},
            ],
        }
        for d in drawn
    ]
    play = {"frame": {"duration": int(DT * 1000), "redraw": False}, "fromcurrent": True}
    settings = replay.settings
    figure = go.Figure(
        data=[*static, *(moving(drawn[0]) if drawn else [])],
        frames=frames,
        layout=go.Layout(
            title=(
                f"{replay.intersection}: {', '.join(settings['methods'])}, "
                f"level {settings['level'] if settings['level'] is not None else 'uncalibrated'}; "
                "sets at 1, 2, 3 s (light) and 4.8 s"
            ),
            xaxis={"range": [x0, x1], "title": "x (m)"},
            yaxis={"range": [y0, y1], "title": "y (m)", "scaleanchor": "x", "scaleratio": 1},
            width=900,
            height=820,
            updatemenus=[
                {
                    "type": "buttons",
                    "showactive": False,
                    "x": 0.0,
                    "y": -0.06,
                    "xanchor": "left",
                    "buttons": [
                        {"label": "play", "method": "animate", "args": [None, play]},
                        {
                            "label": "pause",
                            "method": "animate",
                            "args": [[None], {"mode": "immediate", "frame": {"duration": 0}}],
                        },
                    ],
                }
            ],
            sliders=[
                {
                    "steps": steps,
                    "x": 0.12,
                    "len": 0.88,
                    "currentvalue": {"prefix": "t = ", "suffix": " s", "font": {"color": "black"}},
                    # a label per tick crowds the slider past a few seconds: the current one says it
                    **({"font": {"color": "rgba(0, 0, 0, 0)"}} if len(steps) > 31 else {}),
                }
            ],
        ),
    )
    return figure


def replay_gif(replay: Replay, *, size_in: float = 6.0, dpi: int = 80) -> bytes:
    """The replay as an animated GIF (one frame per tick, 10 frames per second): matplotlib
    frames over the regions, put together by Pillow."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.figure import Figure
    from PIL import Image

    drawn = _drawn(replay)
    figure = Figure(figsize=(size_in, size_in), dpi=dpi, layout="constrained")
    canvas = FigureCanvasAgg(figure)
    ax = figure.subplots()
    for kind, outlines in _region_outlines(replay.regions).items():
        ax.add_collection(
            PolyCollection(outlines, facecolor=REGION_COLOURS.get(kind, "#e0e0e0"), alpha=0.5, lw=0)
        )
    x0, y0, x1, y1 = _extent(drawn)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    sets = {}
    for shown in SHOWN_TIMES:
        opacity, width = _set_style(shown)
        sets[shown] = ax.add_collection(
            PolyCollection([], facecolor=(0.84, 0.15, 0.16, opacity), edgecolor="#d62728", lw=width)
        )
    pasts = ax.add_collection(LineCollection([], colors="black", linewidths=1.4))
    (positions,) = ax.plot([], [], "ko", ms=4)
    title = ax.set_title("", fontsize=9)
    images = []
    for d in drawn:
        for shown, collection in sets.items():
            collection.set_verts(d.sets[shown])
        pasts.set_segments(d.pasts)
        positions.set_data(d.positions[:, 0], d.positions[:, 1])
        title.set_text(
            f"{replay.intersection}  t = {d.t:.1f} s  ({len(d.pasts)} pedestrians; sets at "
            "1, 2, 3, 4.8 s)"
        )
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba())
        images.append(Image.fromarray(rgba[..., :3]).quantize(colors=64))
    buffer = io.BytesIO()
    if images:
        images[0].save(
            buffer,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=int(DT * 1000),
            loop=0,
        )
    return buffer.getvalue()


def write_replay(replay: Replay, folder: str | Path) -> dict[str, Path]:
    """The latency table (CSV) and its summary (JSON), the plotly figure (its JSON, as
    kedro-datasets' ``plotly.JSONDataset`` writes it, and a standalone HTML) and the GIF, in
    ``folder`` (:data:`FILES`)."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    paths = {key: out / name for key, name in FILES.items()}
    replay.latency.to_csv(paths["latency"], index=False)
    paths["summary"].write_text(json.dumps(replay.summary(), indent=2) + "\n")
    figure = replay_figure(replay)
    figure.write_json(paths["figure"])
    figure.write_html(paths["html"], include_plotlyjs=True, auto_play=False)
    paths["gif"].write_bytes(replay_gif(replay))
    return paths
