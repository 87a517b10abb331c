"""Context of every observed chunk at its last observed time t₀ (docs/data.md, "Context").

Per chunk, from samples at or before t₀ only: the state of the pedestrian signal governing the
crosswalk the pedestrian is on or faces and the time since it last changed (from the recording's
traffic-light table, whose rows are state changes: forward-filled), the region at p₀ (crosswalk,
sidewalk, road), the distance along that crosswalk to its far end, and standing or walking with
the time standing. What cannot be known is the value ``unknown`` (NaN for numbers), never a
dropped row; every reason for it is counted.
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pandas as pd
import shapely
from pydantic import Field
from shapely.geometry import shape

from ped_pipeline.parameter_model import section

UNKNOWN = "unknown"
SIGNAL_STATES = {0: "red", 1: "green", 3: "yellow"}  # SinD's codes (pedestrian 3: flashing)
ARMS = ("N", "E", "S", "W")
RAW_FRAMES_PER_FRAME = 3  # SinD's video runs at 3 × the track rate (RawFrameID = 3 × frame)
CONTEXT_COLUMNS = (
    "chunk_id",
    "intersection",
    "recording",
    "track_id",
    "t0",
    "region",
    "crosswalk_arm",
    "crosswalk_remaining_m",
    "signal_state",
    "signal_age_s",
    "motion",
    "time_standing_s",
)


@section("context")
class ContextSettings:
    """The ``context:`` parameters of data_processing (docs/data.md, "Context")."""

    standing_speed: Annotated[
        float, Field(description="m/s: slower at t₀ is standing, at least as fast is walking")
    ] = 0.3
    facing_distance: Annotated[
        float,
        Field(description="m: off a crosswalk, the pedestrian faces a crosswalk at most this far"),
    ] = 5.0
    time_key: Annotated[
        Literal["timestamp", "raw_frame"],
        Field(
            description="the light table's clock: timestamp = timestamp(ms) on the tracks' "
            "timestamp_ms axis (established on the SinD sample); raw_frame = RawFrameID / 3 × dt"
        ),
    ] = "timestamp"
    light_files: Annotated[
        tuple[str, ...],
        Field(description="glob patterns of a recording's light file, in its own folder"),
    ] = ("TrafficLight*.csv", "Traffic_Lights.csv")
    recording_lights: Annotated[
        dict[str, tuple[str, ...]],
        Field(
            description="light file (relative to raw_dir) → glob patterns of the recordings it "
            "serves, for recordings whose folder holds none"
        ),
    ] = field(default_factory=dict)
    signals: Annotated[
        dict[str, dict[str, tuple[str, ...]]],
        Field(
            description="intersection → crosswalk arm → the light columns governing it (its state "
            "when they agree, unknown otherwise)"
        ),
    ] = field(default_factory=dict)
    regions_file: Annotated[
        str,
        Field(
            description="regions GeoJSON in an intersection's folder below raw_dir, used when "
            "`intersections` gives it neither map nor regions (the demo's)"
        ),
    ] = "regions.geojson"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.standing_speed) and self.standing_speed > 0):
            raise ValueError(
                f"context.standing_speed must be a positive speed (m/s), got {self.standing_speed}"
            )
        if not (math.isfinite(self.facing_distance) and self.facing_distance >= 0):
            raise ValueError(
                f"context.facing_distance must be a distance ≥ 0 (m), got {self.facing_distance}"
            )
        for intersection, arms in self.signals.items():
            bad = sorted(set(arms) - set(ARMS))
            if bad:
                raise ValueError(
                    f"context.signals.{intersection}: arms {bad} are not crosswalk arms {ARMS}"
                )


# ---------------------------------------------------------------------------------- signals
@dataclass(frozen=True)
class CrosswalkSignal:
    """One crosswalk's signal on the tracks' clock: the state from each row on (``times`` s,
    sorted), and the time of the change that led to it (NaN: held since the table's first row,
    so its age is not known)."""

    times: np.ndarray
    states: np.ndarray
    changed_at: np.ndarray

    def at(self, t0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """State and age (s) at each ``t0``: the last row at or before it (forward-fill);
        ``unknown`` and NaN before the first row."""
        row = np.searchsorted(self.times, t0, side="right") - 1
        known = row >= 0
        state = np.full(len(t0), UNKNOWN, dtype=object)
        age = np.full(len(t0), np.nan)
        state[known] = self.states[row[known]]
        age[known] = t0[known] - self.changed_at[row[known]]
        age[state == UNKNOWN] = np.nan
        return state, age


def light_times(table: pd.DataFrame, time_key: str, dt: float, source: str) -> np.ndarray:
    """Seconds on the tracks' clock (``t = timestamp_ms / 1000``) of each row of a light table."""
    column = "timestamp(ms)" if time_key == "timestamp" else "RawFrameID"
    if column not in table.columns:
        raise ValueError(f"{source}: no column {column!r} (context.time_key={time_key})")
    values = pd.to_numeric(table[column], errors="coerce").to_numpy(dtype=float)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise ValueError(f"{source}, row {bad[0] + 2}: {column} is not a number")
    return values / 1000.0 if time_key == "timestamp" else values / RAW_FRAMES_PER_FRAME * dt


def crosswalk_signal(
    table: pd.DataFrame, lights: tuple[str, ...], times: np.ndarray, source: str
) -> CrosswalkSignal:
    """The signal of a crosswalk governed by ``lights`` (columns of ``table``): their common
    state in each row (``unknown`` where they disagree or hold a code other than 0, 1, 3)."""
    missing = [c for c in lights if c not in table.columns]
    if missing:
        raise ValueError(
            f"{source}: no light column(s) {missing} (context.signals); it has "
            f"{[c for c in table.columns if c not in ('RawFrameID', 'timestamp(ms)')]}"
        )
    order = np.argsort(times, kind="stable")
    codes = table[list(lights)].apply(pd.to_numeric, errors="coerce").to_numpy(float)[order]
    states = np.full(len(codes), UNKNOWN, dtype=object)
    for code, name in SIGNAL_STATES.items():
        states[codes[:, 0] == code] = name
    states[~(codes == codes[:, :1]).all(axis=1)] = UNKNOWN  # disagreeing (NaN never agrees)
    t = times[order]
    change = np.r_[False, states[1:] != states[:-1]]
    # Carry each change's time forward over the rows that repeat its state.
    last = np.maximum.accumulate(np.where(change, np.arange(len(t)), -1))
    changed_at = np.where(last >= 0, t[np.maximum(last, 0)], np.nan)
    return CrosswalkSignal(times=t, states=states, changed_at=changed_at)


def light_file_of(
    recording: str, raw_dir: Path, settings: ContextSettings
) -> tuple[Path | None, str]:
    """The light file of a recording (``recording_lights`` first, then its folder's files
    matching ``light_files``) and how it was found, or None and why there is none."""
    for path, patterns in settings.recording_lights.items():
        if any(fnmatch.fnmatch(recording, p) for p in patterns):
            file = raw_dir / path
            if not file.is_file():
                raise ValueError(
                    f"context.recording_lights: {path!r} (for {recording}) is no file below "
                    f"raw_dir {raw_dir}"
                )
            return file, "context.recording_lights"
    folder = raw_dir / recording
    found = sorted(
        p
        for p in (folder.iterdir() if folder.is_dir() else ())
        if p.is_file() and any(fnmatch.fnmatch(p.name, g) for g in settings.light_files)
    )
    if len(found) > 1:
        raise ValueError(
            f"recording {recording}: several light files {[p.name for p in found]} match "
            f"context.light_files; name one in context.recording_lights"
        )
    return (found[0], "its folder") if found else (None, "no light file")


def recording_signals(
    recordings: Mapping[str, str], raw_dir: str | Path, settings: ContextSettings, dt: float
) -> tuple[dict[str, dict[str, CrosswalkSignal]], dict[str, str]]:
    """{recording: {arm: signal}} for recordings (→ intersection) with a light file and a
    mapping of their intersection's crosswalks; and, per recording, where its lights came from
    or why it has none."""
    signals: dict[str, dict[str, CrosswalkSignal]] = {}
    sources: dict[str, str] = {}
    for recording, intersection in sorted(recordings.items()):
        file, how = light_file_of(recording, Path(raw_dir), settings)
        governing = settings.signals.get(intersection)
        if file is None:
            sources[recording] = how
            continue
        if not governing:
            sources[recording] = f"{file.name}: no context.signals.{intersection}"
            continue
        table = pd.read_csv(file)
        times = light_times(table, settings.time_key, dt, str(file))
        signals[recording] = {
            arm: crosswalk_signal(table, tuple(lights), times, str(file))
            for arm, lights in governing.items()
        }
        sources[recording] = f"{file.relative_to(raw_dir).as_posix()} ({how})"
    return signals, sources


# ---------------------------------------------------------------------------------- map
@dataclass(frozen=True)
class ContextMap:
    """An intersection's crosswalks (per arm, with the axis across the road), sidewalk and road
    (road ∪ intersection ∪ gap) from its regions FeatureCollection."""

    arms: dict[str, Any]
    sidewalk: Any
    road: Any
    axis_centre: dict[str, np.ndarray]
    axis_unit: dict[str, np.ndarray]
    half_length: dict[str, float]

    @classmethod
    def from_geojson(cls, collection: Mapping) -> ContextMap:
        parts: dict[str, list] = {"sidewalk": [], "road": []}
        arm_parts: dict[str, list] = {}
        for feature in collection["features"]:
            region = feature["properties"]["region"]
            geom = shape(feature["geometry"])
            if region == "crosswalk":
                arm_parts.setdefault(feature["properties"]["arm"], []).append(geom)
            else:
                parts["sidewalk" if region == "sidewalk" else "road"].append(geom)
        arms = {a: shapely.union_all(g) for a, g in sorted(arm_parts.items())}
        centre, unit, half = {}, {}, {}
        for arm, geom in arms.items():
            # The crosswalk's long side runs across the road: its axis; the short sides its ends.
            ring = np.asarray(geom.minimum_rotated_rectangle.exterior.coords)[:4]
            sides = np.roll(ring, -1, axis=0) - ring
            longest = int(np.argmax(np.hypot(sides[:, 0], sides[:, 1])))
            length = float(np.hypot(*sides[longest]))
            centre[arm] = ring.mean(axis=0)
            unit[arm] = sides[longest] / length
            half[arm] = length / 2
        empty = shapely.Polygon()
        return cls(
            arms=arms,
            sidewalk=shapely.union_all(parts["sidewalk"]) if parts["sidewalk"] else empty,
            road=shapely.union_all(parts["road"]) if parts["road"] else empty,
            axis_centre=centre,
            axis_unit=unit,
            half_length=half,
        )

    def locate(
        self, xy: np.ndarray, velocity: np.ndarray, walking: np.ndarray, facing_distance: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Region, crosswalk arm (on it, or faced) and distance along it to its far end at p₀.

        On a crosswalk: that crosswalk; its far end is the end a walker heads for (the sign of
        its velocity along the axis), a stander's the farther end. Off one: the nearest
        crosswalk within ``facing_distance`` (a walker's: among those it is walking towards,
        preferring those whose axis is within 45° of its heading; none when it walks away from
        all of them), and its farther end. Every point against every arm at once: (n, arms)
        arrays, a fixed number of calls (a frame's cost, not one per arm).
        """
        n = len(xy)
        names = list(self.arms)
        arms = np.array([self.arms[a] for a in names], dtype=object)[None, :]  # (1, A)
        unit = np.array([self.axis_unit[a] for a in names]).reshape(-1, 2)  # (A, 2)
        centre = np.array([self.axis_centre[a] for a in names]).reshape(-1, 2)
        half = np.array([self.half_length[a] for a in names], dtype=np.float64)
        points = shapely.points(xy)
        speed = np.hypot(velocity[:, 0], velocity[:, 1])
        inside = shapely.covers(arms, points[:, None]).reshape(n, len(names))
        distance = shapely.distance(arms, points[:, None]).reshape(n, len(names))
        along = np.zeros((n, len(names)))
        # one (n, 2) @ (2,) product per arm, as before: an (n, 2) @ (2, A) product may round
        # differently, and a boundary case would flip
        for j, u in enumerate(unit):
            along[:, j] = np.abs(velocity @ u)
        aligned = walking[:, None] & (along >= math.cos(math.radians(45)) * speed[:, None])
        # Walking towards it: a second on at v₀ would bring the pedestrian closer.
        ahead = shapely.points(xy + velocity)
        towards = ~walking[:, None] | (shapely.distance(arms, ahead[:, None]) < distance)
        region = np.full(n, UNKNOWN, dtype=object)
        region[shapely.covers(self.sidewalk, points)] = "sidewalk"
        region[shapely.covers(self.road, points)] = "road"
        on_crosswalk = inside.any(axis=1)
        region[on_crosswalk] = "crosswalk"
        near = (distance <= facing_distance) & towards
        prefer = np.where((near & aligned).any(axis=1, keepdims=True), near & aligned, near)
        # Where crosswalks overlap (corners), a walker is on the one along its heading.
        on_aligned = np.where(
            (inside & aligned).any(axis=1, keepdims=True), inside & aligned, inside
        )
        rows = np.flatnonzero(on_crosswalk | near.any(axis=1))  # none on a map without arms
        choice = (
            np.zeros(0, dtype=np.int64)
            if len(rows) == 0
            else np.where(
                on_crosswalk[rows],
                np.argmax(on_aligned[rows], axis=1),
                np.argmin(np.where(prefer[rows], distance[rows], np.inf), axis=1),
            )
        )
        arm = np.full(n, UNKNOWN, dtype=object)
        remaining = np.full(n, np.nan)
        for j in np.unique(choice):  # the arms chosen (the frame's few)
            at = rows[choice == j]
            arm[at] = names[j]
            s = (xy[at] - centre[j]) @ unit[j]
            heading = np.sign(velocity[at] @ unit[j])
            toward = on_crosswalk[at] & walking[at] & (heading != 0)
            far_end = np.where(toward, heading, -np.sign(s)) * half[j]
            # On the centre line a stander's farther end is either: half the length.
            far_end = np.where(far_end == 0, half[j], far_end)
            remaining[at] = np.abs(far_end - s)
        return region, arm, remaining


# ---------------------------------------------------------------------------------- the join
def observed_ends(chunks: pd.DataFrame) -> pd.DataFrame:
    """The last real row (t₀, p₀, v₀) of every chunk, in chunk order."""
    real = chunks[~chunks["is_padding"].to_numpy(dtype=bool)]
    last = real.sort_values(["chunk_id", "step"]).groupby("chunk_id", sort=False).tail(1)
    order = pd.Index(chunks["chunk_id"].drop_duplicates())
    return last.set_index("chunk_id").loc[order].reset_index()


def time_standing(chunks: pd.DataFrame, ends: pd.DataFrame, standing_speed: float) -> np.ndarray:
    """Seconds since the last sample (≤ t₀) at which the track moved at ``standing_speed`` or
    faster; from the track's first sample when it never did (a lower bound); 0 when walking."""
    real = chunks[~chunks["is_padding"].to_numpy(dtype=bool)]
    rows = real[["track_id", "t", "vx", "vy"]].sort_values(["track_id", "t"], kind="stable")
    moving = np.hypot(rows["vx"], rows["vy"]).to_numpy() >= standing_speed
    t = rows["t"].to_numpy(dtype=float)
    first = rows.groupby("track_id", sort=False)["t"].transform("min").to_numpy()
    since = pd.Series(np.where(moving, t, np.nan), index=rows.index)
    since = since.groupby(rows["track_id"].to_numpy(), sort=False).ffill().to_numpy()
    start = np.where(np.isnan(since), first, since)
    at = pd.MultiIndex.from_frame(rows[["track_id", "t"]])
    lookup = pd.Series(start, index=at)
    key = pd.MultiIndex.from_frame(ends[["track_id", "t"]])
    return ends["t"].to_numpy(dtype=float) - lookup.loc[key].to_numpy()


def place_context(
    xy: np.ndarray,
    velocity: np.ndarray,
    walking: np.ndarray,
    intersection: np.ndarray,
    *,
    maps: Mapping[str, ContextMap],
    settings: ContextSettings,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Region, crosswalk arm and distance along it to its far end at each p₀ (``xy``), from its
    intersection's map (:meth:`ContextMap.locate`), and why the arm (so the signal) is unknown
    (empty where it is known)."""
    n = len(xy)
    region = np.full(n, UNKNOWN, dtype=object)
    arm = np.full(n, UNKNOWN, dtype=object)
    remaining = np.full(n, np.nan)
    why = np.full(n, "", dtype=object)
    for name in pd.unique(intersection):
        rows = np.flatnonzero(intersection == name)
        if name not in maps:
            why[rows] = "no map or regions for the intersection"
            continue
        region[rows], arm[rows], remaining[rows] = maps[name].locate(
            xy[rows], velocity[rows], walking[rows], settings.facing_distance
        )
    why[(why == "") & (arm == UNKNOWN)] = "no crosswalk on or faced (context.facing_distance)"
    return region, arm, remaining, why


def window_time_standing(speeds: np.ndarray, dt: float, standing_speed: float) -> np.ndarray:
    """Seconds standing at the end of each observed window (``speeds`` (B, W), oldest first):
    since its last sample at ``standing_speed`` or faster, from the window's first sample when
    none is (a lower bound, as :func:`time_standing` from a track's first sample); 0 walking."""
    moving = speeds >= standing_speed
    last = np.where(moving.any(axis=1), speeds.shape[1] - 1 - np.argmax(moving[:, ::-1], axis=1), 0)
    return (speeds.shape[1] - 1 - last) * dt


def live_context(  # noqa: PLR0913 (the pedestrians' parts of a context, by name)
    past: np.ndarray,
    intersection: np.ndarray,
    signal_state: np.ndarray,
    signal_age_s: np.ndarray,
    *,
    maps: Mapping[str, ContextMap],
    settings: ContextSettings,
    dt: float,
) -> dict[str, np.ndarray]:
    """The context of pedestrians at prediction time, as :func:`join_context` gives a chunk's
    (its columns but the ids and t₀, as arrays), from each one's observed window ``past`` (B, W, ≥ 4:
    x y vx vy …) and its intersection's map; the signal as the caller observes it (``unknown``
    and NaN when not given). Time standing counts from the window's first sample at most."""
    velocity = past[:, -1, 2:4]
    speeds = np.hypot(past[:, :, 2], past[:, :, 3])
    walking = speeds[:, -1] >= settings.standing_speed
    region, arm, remaining, _ = place_context(
        past[:, -1, :2], velocity, walking, intersection, maps=maps, settings=settings
    )
    return {
        "region": region,
        "crosswalk_arm": arm,
        "crosswalk_remaining_m": remaining,
        "signal_state": np.asarray(signal_state, dtype=object),
        "signal_age_s": np.asarray(signal_age_s, dtype=float),
        "motion": np.where(walking, "walking", "standing").astype(object),
        "time_standing_s": np.where(
            walking, 0.0, window_time_standing(speeds, dt, settings.standing_speed)
        ),
    }


def signal_state_name(value: Any) -> str:
    """A signal state as given live (a name, any case, or SinD's code 0 / 1 / 3; missing:
    ``unknown``); a ValueError for anything else."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return UNKNOWN
    if isinstance(value, str):
        name = value.strip().lower()
        if name in {*SIGNAL_STATES.values(), UNKNOWN}:
            return name
        try:
            value = float(name)
        except ValueError:
            value = math.nan
    code = float(value)
    if code in SIGNAL_STATES:
        return SIGNAL_STATES[int(code)]
    raise ValueError(
        f"signal_state {value!r}: expected one of {', '.join(SIGNAL_STATES.values())}, {UNKNOWN} "
        f"or SinD's codes {', '.join(map(str, SIGNAL_STATES))}"
    )


def join_context(
    chunks: pd.DataFrame,
    maps: Mapping[str, ContextMap],
    signals: Mapping[str, Mapping[str, CrosswalkSignal]],
    settings: ContextSettings,
) -> tuple[pd.DataFrame, dict]:
    """One row per chunk (``CONTEXT_COLUMNS``) at its t₀, and the counts of every value and of
    every reason a signal is unknown."""
    ends = observed_ends(chunks)
    n = len(ends)
    velocity = ends[["vx", "vy"]].to_numpy(dtype=float)
    walking = np.hypot(velocity[:, 0], velocity[:, 1]) >= settings.standing_speed
    t0 = ends["t"].to_numpy(dtype=float)
    state = np.full(n, UNKNOWN, dtype=object)
    age = np.full(n, np.nan)
    intersection = ends["intersection"].to_numpy(dtype=object)
    recording = ends["recording"].to_numpy(dtype=object)
    region, arm, remaining, why = place_context(
        ends[["x", "y"]].to_numpy(dtype=float),
        velocity,
        walking,
        intersection,
        maps=maps,
        settings=settings,
    )
    for name in pd.unique(recording):
        rows = np.flatnonzero((recording == name) & (why == ""))
        if name not in signals:
            why[rows] = "no light file or no context.signals for the recording"
            continue
        for a in pd.unique(arm[rows]):
            sub = rows[arm[rows] == a]
            if a not in signals[name]:
                why[sub] = "crosswalk arm not in context.signals"
                continue
            signal = signals[name][a]
            state[sub], age[sub] = signal.at(t0[sub])
            unknown = sub[state[sub] == UNKNOWN]
            why[unknown] = np.where(
                t0[unknown] < signal.times[0],
                "t0 before the light table's first row",
                "the crosswalk's lights disagree",
            )
    table = pd.DataFrame(
        {
            "chunk_id": ends["chunk_id"].to_numpy(),
            "intersection": intersection,
            "recording": recording,
            "track_id": ends["track_id"].to_numpy(),
            "t0": t0,
            "region": region,
            "crosswalk_arm": arm,
            "crosswalk_remaining_m": remaining,
            "signal_state": state,
            "signal_age_s": age,
            "motion": np.where(walking, "walking", "standing").astype(object),
            "time_standing_s": np.where(
                walking, 0.0, time_standing(chunks, ends, settings.standing_speed)
            ),
        }
    )
    report = context_counts(table, why)
    return table, report


def context_counts(table: pd.DataFrame, why: np.ndarray) -> dict:
    """Counts of every context value, overall and per intersection, and of unknown signals by
    reason."""

    def counts(column: pd.Series) -> dict[str, int]:
        return {str(k): int(v) for k, v in column.value_counts().sort_index().items()}

    columns = ("signal_state", "region", "crosswalk_arm", "motion")
    return {
        "chunks": int(len(table)),
        **{c: counts(table[c]) for c in columns},
        "signal_age_unknown": int(table["signal_age_s"].isna().sum()),
        "signal_unknown_by_reason": counts(pd.Series(why[why != ""])),
        "by_intersection": {
            str(name): {"chunks": int(len(g)), **{c: counts(g[c]) for c in columns}}
            for name, g in table.groupby("intersection", sort=True)
        },
    }
