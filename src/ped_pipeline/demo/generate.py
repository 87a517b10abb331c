"""Generate the demo: recordings of pedestrians at a signalized intersection, with ground truth.

``generate_demo(DemoConfig)`` → ``DemoData``: samples in SinD's columns plus each frame's phase,
one traffic-light table per recording, the regions GeoJSON and a table of pedestrians. Everything
follows from ``config.seed`` (same seed and config → identical tables).

How a track is made (all pedestrians at once, numpy):

1. Each pedestrian gets a behaviour (exact counts from the mix), an arm or corner (balanced over
   the four arms and both directions), a recording and a free walking speed.
2. Its canonical path (``behaviours``) is timed by five (t, s) knots; crosswalk users are timed
   against their recording's signal plan: ``cross_green`` reaches the kerb on green,
   ``wait_then_cross`` on red and waits for green plus a reaction time, ``cross_red`` on red.
3. s(t) is smoothed (smooth starts and stops), mapped to positions along the path, and the path is
   smoothed (round corners). Positions are computed on a grid that reaches ``pad`` frames beyond
   each end of the track, so the track is a window of a longer walk.
4. Noise: small correlated jitter, slow body drift and a lateral gait sway while walking. vx, vy,
   ax, ay are Savitzky–Golay derivatives of the noisy positions, so they agree with them
   (|x_{k+1} − x_k − dt·v_k| is a few mm) and never are all exactly zero.
5. Phases come from the noise-free canonical positions and the timing (see ``behaviours``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import pandas as pd
from pydantic import Field, model_validator
from scipy.ndimage import gaussian_filter1d
from scipy.signal import savgol_filter

from ped_pipeline.demo.behaviours import (
    BEHAVIOURS,
    CROSSWALK_BEHAVIOURS,
    CURB,
    FAR_CURB,
    N_POINTS,
    PHASE_TO_ORACLE,
    PHASES,
    Walking,
    arc_lengths,
    crosswalk_paths,
    diagonal_paths,
    extend_paths,
    interp_rows,
    sidewalk_paths,
    standing_points,
    timing_knots,
)
from ped_pipeline.demo.intersection import ARMS, Geometry, regions_geojson, rotate_quarter, to_world
from ped_pipeline.demo.lights import DT, MS_PER_FRAME, SignalPlan
from ped_pipeline.parameter_model import keyword_inputs, section

FEATURES = ("x", "y", "vx", "vy", "ax", "ay")
DECIMALS = 4  # 0.1 mm, 0.1 mm/s: written values are rounded, so files are compact and exact
COMPASS = ("E", "NE", "N", "NW", "W", "SW", "S", "SE")


@section("demo.noise")
class Noise:
    """Measurement and body noise added to the smooth paths (m)."""

    jitter_m: float = 0.01  # std of position noise correlated over ~1 frame
    drift_m: float = 0.03  # std of slow body drift (correlated over ~1.5 s), also when standing
    sway_m: float = 0.015  # amplitude of the lateral gait sway at walking speed
    sway_hz: tuple[float, float] = (0.8, 1.0)  # stride frequency range


@section("demo.smoothing")
class Smoothing:
    """Smoothing of the ideal motion and the derivative filter (s, samples)."""

    speed_sigma_s: float = 0.7  # Gaussian σ on s(t): starts and stops take ~2 s
    path_sigma_s: float = 0.6  # Gaussian σ on positions: rounds corners
    velocity_window: int = 9  # Savitzky–Golay window (odd) for vx, vy
    acceleration_window: int = 15  # … for ax, ay
    order: int = 2

    def __post_init__(self) -> None:
        for window in (self.velocity_window, self.acceleration_window):
            if window % 2 == 0 or window <= self.order:
                raise ValueError(f"demo smoothing: windows must be odd and > order, got {self}")


def _every_behaviour(kwargs: dict[str, Any]) -> dict[str, Any]:
    """A given ``behaviour_mix`` lists every behaviour (those it leaves out: 0)."""
    if kwargs.get("behaviour_mix") is not None:
        kwargs["behaviour_mix"] = {**{b: 0.0 for b in BEHAVIOURS}, **dict(kwargs["behaviour_mix"])}
    return kwargs


@section("demo")
class DemoConfig:
    """Everything the demo depends on (the ``demo:`` parameters but ``output_dir``; their
    meanings: conf/base/parameters_demo_data.yml and docs/demo_data.md)."""

    seed: int = 20240601
    n_pedestrians: Annotated[int, Field(description="tracks in all")] = 220
    n_recordings: Annotated[
        int, Field(description="Demo/demo_001 … ; pedestrians are spread evenly over them")
    ] = 4
    recording_duration_s: float = 600.0
    intersection: Annotated[str, Field(description="the intersection's name")] = "Demo"
    behaviour_mix: Annotated[
        dict[str, float],
        Field(description="fractions (normalised); counts are exact (largest remainder)"),
    ] = field(
        default_factory=lambda: {
            "cross_green": 0.25,
            "wait_then_cross": 0.2,
            "cross_red": 0.1,
            "cross_diagonal": 0.1,
            "walk_sidewalk": 0.25,
            "stand": 0.1,
        }
    )
    geometry: Geometry = field(default_factory=Geometry)
    lights: SignalPlan = field(default_factory=SignalPlan)
    walking: Walking = field(default_factory=Walking)
    noise: Noise = field(default_factory=Noise)
    smoothing: Smoothing = field(default_factory=Smoothing)

    @model_validator(mode="before")
    @classmethod
    def _fill_behaviour_mix(cls, data: Any) -> Any:
        return keyword_inputs(data, _every_behaviour)

    def __post_init__(self) -> None:
        if self.n_pedestrians < 1 or self.n_recordings < 1:
            raise ValueError("demo: n_pedestrians and n_recordings must be at least 1")
        unknown = set(self.behaviour_mix) - set(BEHAVIOURS)
        if (
            unknown
            or any(v < 0 for v in self.behaviour_mix.values())
            or not sum(self.behaviour_mix.values()) > 0
        ):
            raise ValueError(
                f"demo.behaviour_mix: fractions ≥ 0 of {BEHAVIOURS}, got {dict(self.behaviour_mix)}"
            )
        red = self.lights.cycle_s - self.lights.pedestrian_green_s - self.lights.pedestrian_flash_s
        if red < 12.0:
            raise ValueError(f"demo lights: the pedestrian red lasts {red:.1f} s, need ≥ 12 s")
        if self.recording_duration_s < 2 * self.lights.cycle_s + self.walking.wait_s[1] + 120.0:
            raise ValueError(
                "demo.recording_duration_s is too short for the signal cycle and walks"
            )


@section("demo")
class DemoSettings(DemoConfig):
    """The whole ``demo:`` section: the generator's settings and where the pipeline writes."""

    output_dir: Annotated[
        str | None,
        Field(
            description="the demo's raw folder, written only when raw_dir (data_processing) is "
            "this folder"
        ),
    ] = None


@dataclass
class DemoData:
    """The generated demo.

    ``tracks``: one row per sample (recording, track_id, raw_id, frame, timestamp_ms, x … ay,
    behaviour, phase, arm), sorted by recording, raw id number, frame. ``pedestrians``: one row per
    track. ``traffic_lights``: recording → SinD traffic-light table. ``regions``: GeoJSON.
    """

    tracks: pd.DataFrame
    pedestrians: pd.DataFrame
    traffic_lights: dict[str, pd.DataFrame]
    regions: dict


def allocate(n: int, mix: Mapping[str, float]) -> np.ndarray:
    """Exact counts per behaviour (``BEHAVIOURS`` order) summing to ``n`` (largest remainder)."""
    share = np.array([mix.get(b, 0.0) for b in BEHAVIOURS], dtype=float)
    share = share / share.sum() * n
    counts = np.floor(share).astype(np.int64)
    order = np.lexsort((np.arange(len(share)), -(share - counts)))
    counts[order[: n - counts.sum()]] += 1
    return counts


def _balanced_placement(
    rng: np.random.Generator, behaviour: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Quarter turns (arm) and mirror (direction) per pedestrian, cycling through all 8 per behaviour."""
    combo = np.empty(len(behaviour), dtype=np.int64)
    for b in np.unique(behaviour):  # six behaviours, not a loop over samples
        members = np.flatnonzero(behaviour == b)
        combo[members] = rng.permutation(len(members)) % 8
    return combo // 2, combo % 2 == 1


def _compass(vectors: np.ndarray) -> np.ndarray:
    angle = np.arctan2(vectors[:, 1], vectors[:, 0])
    return np.array(COMPASS, dtype=object)[np.rint(angle / (np.pi / 4)).astype(np.int64) % 8]


def _correlated_noise(rng: np.random.Generator, shape: tuple[int, ...], sigma: float) -> np.ndarray:
    """Gaussian-filtered white noise along axis 1 with unit standard deviation."""
    delta = np.zeros(int(8 * sigma) + 1)
    delta[len(delta) // 2] = 1.0
    norm = np.sqrt((gaussian_filter1d(delta, sigma) ** 2).sum()) if sigma > 0 else 1.0
    white = rng.standard_normal(shape)
    return (gaussian_filter1d(white, sigma, axis=1, mode="wrap") if sigma > 0 else white) / norm


def generate_demo(config: DemoConfig) -> DemoData:
    """Generate every recording, light table and ground truth of the demo (see the module doc)."""
    geometry, walking, plan, smooth = (
        config.geometry,
        config.walking,
        config.lights,
        config.smoothing,
    )
    assign, paths_rng, timing, noise_rng = (
        np.random.default_rng(s) for s in np.random.SeedSequence(config.seed).spawn(4)
    )
    n = config.n_pedestrians
    counts = allocate(n, config.behaviour_mix)
    behaviour = np.repeat(np.arange(len(BEHAVIOURS)), counts)
    quarter, mirror = _balanced_placement(assign, behaviour)
    speed = walking.speeds(assign, n)
    recording = assign.permutation(n) % config.n_recordings
    offset = assign.integers(0, plan.frames["cycle"], config.n_recordings)

    # Canonical paths, crossing stretch and timing inputs, behaviour by behaviour.
    points = np.empty((n, N_POINTS, 2))
    last = np.empty(n, dtype=np.int64)  # index of each path's real last waypoint
    factor = np.ones(n)
    code = {b: i for i, b in enumerate(BEHAVIOURS)}
    for name, build in (
        ("cross_green", crosswalk_paths),
        ("wait_then_cross", crosswalk_paths),
        ("cross_red", crosswalk_paths),
        ("cross_diagonal", diagonal_paths),
        ("walk_sidewalk", sidewalk_paths),
    ):
        members = behaviour == code[name]
        made = build(paths_rng, int(members.sum()), geometry, walking)
        points[members], last[members] = extend_paths(made), made.shape[1] - 1
    members = behaviour == code["stand"]
    points[members], last[members] = (
        extend_paths(standing_points(paths_rng, int(members.sum()), geometry)),
        1,
    )
    factor[np.isin(behaviour, [code["cross_green"], code["wait_then_cross"]])] = (
        walking.crossing_speed_factor
    )
    factor[np.isin(behaviour, [code["cross_red"], code["cross_diagonal"]])] = (
        walking.hurry_speed_factor
    )

    cum = arc_lengths(points)
    crossing = np.isin(behaviour, [code[b] for b in (*CROSSWALK_BEHAVIOURS, "cross_diagonal")])
    standing = behaviour == code["stand"]
    total = np.where(standing, 0.0, np.take_along_axis(cum, last[:, None], axis=1)[:, 0])
    kerb_s = np.where(crossing, cum[:, CURB], total / 2)
    cross_s = np.where(crossing, cum[:, FAR_CURB] - cum[:, CURB], 0.0)
    wait = np.where(standing, timing.uniform(*walking.stand_duration_s, n), 0.0)
    t_kerb = kerb_s / speed

    # Timing against the lights (crosswalk users) or anywhere in the recording (everyone else).
    frames = plan.frames
    duration_f = round(config.recording_duration_s / DT)
    red_s = (frames["cycle"] - frames["pedestrian_green"] - frames["pedestrian_flash"]) * DT
    green_s = frames["pedestrian_green"] * DT
    after_kerb = cross_s / (speed * factor) + (total - kerb_s - cross_s) / speed
    lights_user = np.isin(behaviour, [code[b] for b in CROSSWALK_BEHAVIOURS])
    lo = np.ceil((t_kerb + walking.wait_s[1] + 2.0) / DT)
    hi = duration_f - np.ceil((after_kerb + green_s + walking.reaction_s[1] + 2.0) / DT)
    pick = timing.random(n)
    green = np.full(n, np.nan)
    green[lights_user] = DT * plan.green_starts(
        quarter[lights_user],
        offset[recording][lights_user],
        lo[lights_user],
        hi[lights_user],
        pick[lights_user],
    )
    u = timing.random(n)
    waits = np.minimum(timing.uniform(*walking.wait_s, n), red_s - 1.0)
    reaction = timing.uniform(*walking.reaction_s, n)
    kerb_abs = np.select(
        [
            behaviour == code["cross_green"],
            behaviour == code["wait_then_cross"],
            behaviour == code["cross_red"],
        ],
        [green + u * (green_s - 4.0), green + reaction - waits, green - 8.0 - u * (red_s - 10.0)],
        np.nan,
    )
    first_frame = np.rint((kerb_abs - t_kerb) / DT)
    is_wait = behaviour == code["wait_then_cross"]
    wait = np.where(is_wait, green + reaction - (first_frame * DT + t_kerb), wait)
    knots_t, knots_s = timing_knots(
        kerb_s, cross_s, total, speed=speed, crossing_factor=factor, wait=wait
    )
    n_frames = np.floor(knots_t[:, -1] / DT).astype(np.int64) + 1
    free_start = np.floor(timing.random(n) * np.maximum(duration_f - n_frames, 1))
    first_frame = np.where(lights_user, first_frame, free_start).astype(np.int64)

    # Motion on a grid reaching `pad` frames beyond both ends of every track.
    pad = (
        int(np.ceil(4 * max(smooth.speed_sigma_s, smooth.path_sigma_s) / DT))
        + smooth.acceleration_window
    )
    grid = (np.arange(n_frames.max() + 2 * pad) - pad) * DT
    t = np.broadcast_to(grid, (n, len(grid)))
    s = interp_rows(t, knots_t, knots_s)
    s = gaussian_filter1d(s, smooth.speed_sigma_s / DT, axis=1, mode="nearest")
    canonical = gaussian_filter1d(
        interp_rows(s, cum, points), smooth.path_sigma_s / DT, axis=1, mode="nearest"
    )
    clean = to_world(canonical, quarter, mirror, geometry)

    noise = config.noise
    shape = clean.shape
    jitter = noise.jitter_m * _correlated_noise(noise_rng, shape, 1.0)
    drift = noise.drift_m * _correlated_noise(noise_rng, shape, 1.5 / DT)
    velocity = np.gradient(clean, DT, axis=1)
    pace = np.linalg.norm(velocity, axis=-1)
    normal = np.divide(
        np.stack([-velocity[..., 1], velocity[..., 0]], axis=-1),
        pace[..., None],
        out=np.zeros(shape),
        where=pace[..., None] > 1e-6,
    )
    hz = noise_rng.uniform(*noise.sway_hz, n)[:, None]
    phase0 = noise_rng.uniform(0, 2 * np.pi, n)[:, None]
    amplitude = noise.sway_m * noise_rng.uniform(0.5, 1.5, n)[:, None]
    sway = (
        amplitude * np.minimum(pace / speed[:, None], 1.2) * np.sin(2 * np.pi * hz * t + phase0)
    )[..., None] * normal
    observed = clean + jitter + drift + sway
    vel = savgol_filter(observed, smooth.velocity_window, smooth.order, deriv=1, delta=DT, axis=1)
    acc = savgol_filter(
        observed, smooth.acceleration_window, smooth.order, deriv=2, delta=DT, axis=1
    )

    # Ground-truth phase per sample, from the noise-free canonical motion.
    cx, cy = canonical[..., 0], canonical[..., 1]
    hw = geometry.road_half_width
    in_crosswalk = (
        (np.abs(cx) <= hw) & (cy >= geometry.crosswalk_near) & (cy <= geometry.crosswalk_far)
    )
    on_sidewalk = (np.abs(cx) >= hw) & (np.abs(cy) >= hw)
    b = behaviour[:, None]
    kerb_wait = is_wait[:, None] & (t >= knots_t[:, 1:2]) & (t <= knots_t[:, 2:3])
    phase = np.select(
        [
            b == code["stand"],
            lights_user[:, None] & in_crosswalk,
            kerb_wait,
            (b == code["cross_diagonal"]) & ~on_sidewalk,
        ],
        [
            PHASES.index("standing"),
            PHASES.index("crossing_crosswalk"),
            PHASES.index("waiting"),
            PHASES.index("crossing_outside"),
        ],
        PHASES.index("walking_sidewalk"),
    )

    # Crop every track to its frames and assemble the tables.
    k = np.arange(len(grid))[None, :] - pad
    keep = (k >= 0) & (k < n_frames[:, None])
    who = np.broadcast_to(np.arange(n)[:, None], keep.shape)[keep]
    frame = (first_frame[:, None] + k)[keep]
    rank = (
        pd.DataFrame({"recording": recording, "first": first_frame, "i": np.arange(n)})
        .sort_values(["recording", "first", "i"])
        .groupby("recording")
        .cumcount()
        .sort_index()
        .to_numpy()
    )
    recording_names = np.array(
        [f"{config.intersection}/demo_{r + 1:03d}" for r in range(config.n_recordings)],
        dtype=object,
    )
    raw_id = np.array([f"P{r}" for r in rank], dtype=object)
    track_id = recording_names[recording] + "/" + raw_id
    arm = np.where(lights_user, np.array(ARMS, dtype=object)[quarter], None)
    values = np.concatenate([observed, vel, acc], axis=-1)[keep]
    tracks = pd.DataFrame(
        {
            "recording": recording_names[recording][who],
            "track_id": track_id[who],
            "raw_id": raw_id[who],
            "frame": frame,
            "timestamp_ms": frame * MS_PER_FRAME,
            **{name: np.round(values[:, j], DECIMALS) for j, name in enumerate(FEATURES)},
            "behaviour": np.array(BEHAVIOURS, dtype=object)[behaviour][who],
            "phase": np.array(PHASES, dtype=object)[phase[keep]],
            "arm": arm[who],
        }
    )
    tracks["_rank"] = rank[who]
    tracks = tracks.sort_values(["recording", "_rank", "frame"], kind="stable").drop(
        columns="_rank"
    )
    tracks = tracks.reset_index(drop=True)

    heading = np.where(behaviour[:, None] == code["cross_diagonal"], [1.0, -1.0], [1.0, 0.0])
    heading[:, 0] *= np.where(mirror, -1.0, 1.0)
    heading = rotate_quarter(heading, quarter)
    direction = np.where(crossing, _compass(heading), None)
    pedestrians = (
        pd.DataFrame(
            {
                "recording": recording_names[recording],
                "track_id": track_id,
                "raw_id": raw_id,
                "behaviour": np.array(BEHAVIOURS, dtype=object)[behaviour],
                "arm": arm,
                "direction": direction,
                "speed": np.round(speed, DECIMALS),
                "first_frame": first_frame,
                "n_frames": n_frames,
                "wait_s": np.round(np.where(is_wait, wait, 0.0), DECIMALS),
            }
        )
        .sort_values(["recording", "first_frame", "track_id"], kind="stable")
        .reset_index(drop=True)
    )

    last_frame = pd.Series(first_frame + n_frames).groupby(recording).max()
    traffic_lights = {
        recording_names[r]: plan.table(max(duration_f, int(last_frame.get(r, 0))), int(offset[r]))
        for r in range(config.n_recordings)
    }
    return DemoData(
        tracks=tracks,
        pedestrians=pedestrians,
        traffic_lights=traffic_lights,
        regions=regions_geojson(geometry, config.intersection),
    )


def chunk_ground_truth(
    frames: pd.DataFrame, chunk_length: int = 50, min_chunk_length: int = 2
) -> pd.DataFrame:
    """Per-frame ground truth (track_id, frame, phase, behaviour) → one row per chunk.

    Chunks are cut as the data_processing pipeline cuts them: rows of each track from its first
    sample, ``chunk_length`` at a time, a last chunk with fewer than ``min_chunk_length`` rows
    dropped. ``phase`` is the majority phase (ties: the earlier one in ``PHASES``), ``phase_share``
    its fraction of the chunk's rows, ``oracle_label`` = ``PHASE_TO_ORACLE[phase]``.
    """
    ordered = frames.sort_values(["track_id", "frame"], kind="stable").reset_index(drop=True)
    chunk_index = ordered.groupby("track_id", sort=False).cumcount().to_numpy() // chunk_length
    ordered = ordered.assign(chunk_index=chunk_index, _order=ordered["phase"].map(PHASES.index))
    counts = ordered.groupby(["track_id", "chunk_index", "phase", "_order"], sort=False).size()
    counts = counts.rename("rows").reset_index()
    sizes = counts.groupby(["track_id", "chunk_index"], sort=False)["rows"].transform("sum")
    counts = counts.assign(n_frames=sizes).sort_values(
        ["track_id", "chunk_index", "rows", "_order"],
        ascending=[True, True, False, True],
        kind="stable",
    )
    best = counts.drop_duplicates(["track_id", "chunk_index"]).reset_index(drop=True)
    best = best[best["n_frames"] >= min_chunk_length]
    behaviour = ordered.drop_duplicates("track_id").set_index("track_id")["behaviour"]
    return pd.DataFrame(
        {
            "chunk_id": best["track_id"] + "#" + best["chunk_index"].astype(str),
            "track_id": best["track_id"],
            "chunk_index": best["chunk_index"].astype(np.int64),
            "phase": best["phase"],
            "phase_share": best["rows"] / best["n_frames"],
            "oracle_label": best["phase"].map(PHASE_TO_ORACLE),
            "behaviour": behaviour.reindex(best["track_id"]).to_numpy(),
            "n_frames": best["n_frames"].astype(np.int64),
        }
    ).reset_index(drop=True)


def is_demo_folder(raw_dir: str | Path, output_dir: str | Path) -> bool:
    """Whether ``raw_dir`` (the recordings a run processes) is the demo's ``output_dir``: the demo
    is written only there, so that it never lands among a user's recordings."""
    return Path(raw_dir).expanduser().resolve() == Path(output_dir).expanduser().resolve()
