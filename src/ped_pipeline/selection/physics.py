"""The physics bound, a model-free anchor (docs/method.md §8).

R_k = X₀(p₀ + v₀·t) ⊕ box(½·a_max·t²) with t = k·dt: a double integrator from (p₀, v₀) whose
acceleration is at most ``a_max`` per axis, Minkowski-summed with X₀ = ⟨0, G₀⟩. The shape of R_k
is the same for every instance, so area and containment are computed for all instances at once.

Options (docs/calibration.md):

* ``frame``: ``axis`` (default) boxes the acceleration per world axis; ``heading`` turns the box
  to the pedestrian's heading θ (per instance, X₀ stays as given): box(h) becomes ⟨0, h·R(θ)⟩, so
  along-track and cross-track accelerations are bounded. A NaN heading keeps the world axes.
* ``v0``: the instance's measured velocity (default), or :func:`causal_velocity` from observed
  positions only (no sample after p₀).

``a_max: auto`` (:func:`calibrate_a_max`) picks the smallest a_max whose inclusion at the final
step reaches a target on a calibration set (the validation tracks' instances).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from ped_pipeline.reachability import ReachabilityOptions, Zonotope
from ped_pipeline.reachability.zonotope import GAUGE_INSIDE_TOL, area_2d, gauge_2d
from ped_pipeline.trajectories import DT  # SinD sample period

from .instances import instance_arrays

if TYPE_CHECKING:  # both import this module's constants
    from .context import InstanceInfo
    from .settings import SelectionSettings

logger = logging.getLogger(__name__)

PAPER_X0 = ((0.5, 0.0, 0.25), (0.0, 0.5, 0.15))
PHYSICS_FRAMES = ("axis", "heading")
V0_ESTIMATORS = ("measured", "causal")
CAUSAL_ROWS = 8  # rows (0.8 s): the smallest calibrated areas on SinD (docs/calibration.md)


def causal_velocity(positions: np.ndarray, rows: int = CAUSAL_ROWS, dt: float = DT) -> np.ndarray:
    """v₀ from observed positions only: the backward difference (x_L−1 − x_L−1−rows) / (rows·dt).

    ``positions``: (..., L, 2), the observed rows up to p₀ (the last row); returns (..., 2). Uses no
    sample after p₀, unlike SinD's smoothed velocities (docs/calibration.md).
    """
    if not 1 <= int(rows) < positions.shape[-2]:
        raise ValueError(
            f"v0 causal rows must be an integer in [1, {positions.shape[-2] - 1}], got {rows!r}"
        )
    return (positions[..., -1, :] - positions[..., -1 - int(rows), :]) / (int(rows) * dt)


def _box_axes(heading: np.ndarray | None) -> np.ndarray:
    """The unit generators (2, 2) of the acceleration box, or (N, 2, 2) turned by each heading
    (NaN: the world axes)."""
    if heading is None:
        return np.eye(2)
    a = np.nan_to_num(np.asarray(heading, dtype=np.float64), nan=0.0)
    c, s = np.cos(a), np.sin(a)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


def _frame_heading(frame: str, heading: np.ndarray | None) -> np.ndarray | None:
    if frame not in PHYSICS_FRAMES:
        raise ValueError(f"physics.frame must be one of {PHYSICS_FRAMES}, got {frame!r}")
    if frame == "axis":
        return None
    if heading is None:
        raise ValueError("physics.frame: heading needs the pedestrians' headings")
    return np.asarray(heading, dtype=np.float64)


def physics_generators(
    steps: int,
    a_max: float,
    *,
    dt: float = DT,
    x0_generators=PAPER_X0,
    heading: np.ndarray | None = None,
) -> np.ndarray:
    """Generators of R_1 … R_steps: [G₀, h_k·B] with h_k = ½·a_max·(k·dt)² and B the box axes:
    (steps, 2, q) for the world axes, (N, steps, 2, q) with one heading per instance (N,)."""
    g0 = np.asarray(x0_generators, dtype=np.float64).reshape(2, -1)
    t = np.arange(1, steps + 1) * dt
    h = 0.5 * a_max * t * t  # (S,)
    axes = _box_axes(heading)  # (2, 2) or (N, 2, 2)
    box = h[:, None, None] * axes[..., None, :, :]  # (S, 2, 2) or (N, S, 2, 2)
    g0 = np.broadcast_to(g0, (*box.shape[:-2], *g0.shape))
    return np.concatenate([g0, box], axis=-1)


def physics_gauge(
    p0: np.ndarray,
    v0: np.ndarray,
    truth: np.ndarray,
    a_max: float,
    *,
    dt: float = DT,
    x0_generators=PAPER_X0,
    frame: str = "axis",
    heading: np.ndarray | None = None,
    path: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Gauge (N, S) of the truth in R_1 … R_S (:func:`~ped_pipeline.reachability.zonotope.gauge_2d`)
    and the exact areas: (S,) in the ``axis`` frame (one shape for all), (N, S) in ``heading``.

    ``frame``: ``axis`` | ``heading`` (needs ``heading`` (N,) in rad, e.g.
    :func:`~ped_pipeline.selection.history.heading` of the observed chunk). ``path``: the centres'
    displacement from p₀ (N, S, 2) instead of v₀·t (the ``learned_centre`` method).
    """
    n, steps = truth.shape[:2]
    turned = _frame_heading(frame, heading)
    generators = physics_generators(
        steps, a_max, dt=dt, x0_generators=x0_generators, heading=turned
    )
    t = np.arange(1, steps + 1) * dt
    if path is None:
        path = v0[:, None, :] * t[None, :, None]
    centres = p0[:, None, :] + path  # (N, S, 2)
    gauge = gauge_2d(centres, generators, truth) if n else np.zeros((0, steps))
    return gauge, area_2d(generators)


def physics_bound(
    p0: np.ndarray,
    v0: np.ndarray,
    truth: np.ndarray,
    a_max: float,
    *,
    dt: float = DT,
    x0_generators=PAPER_X0,
) -> tuple[np.ndarray, np.ndarray]:
    """Inclusion (N, S) and area (S,) of R_1 … R_S for N instances (truth (N, S, 2)), world axes
    (inclusion = :func:`physics_gauge` ≤ 1 up to round-off)."""
    gauge, area = physics_gauge(p0, v0, truth, a_max, dt=dt, x0_generators=x0_generators)
    return gauge <= 1.0 + GAUGE_INSIDE_TOL, area


def required_a_max(
    offset: np.ndarray, t: float, x0_generators=PAPER_X0, heading: np.ndarray | None = None
) -> np.ndarray:
    """Smallest a ≥ 0 with offset ∈ X₀ ⊕ box(½·a·t²), per row of ``offset`` (N, 2), exactly;
    ``heading`` (N,): the box turned to each heading (``physics.frame: heading``).

    The facet normals of X₀ ⊕ box are those of X₀'s generators and the box's two axes; along
    normal n the set reaches Σ_j |nᵀg_j| + h·Σ_a |nᵀb_a| (b_a the box's unit axes), linear in the
    half-width h, so the smallest h is the largest of the per-normal requirements.
    """
    g0 = np.asarray(x0_generators, dtype=np.float64)
    dirs = g0[:, np.linalg.norm(g0, axis=0) > 0]
    axes = np.broadcast_to(_box_axes(heading), (len(offset), 2, 2))  # (N, 2, 2), columns b_a
    x0_normals = np.vstack([-dirs[1], dirs[0]]) / np.linalg.norm(dirs, axis=0)  # (2, p₀)
    normals = np.concatenate(
        [np.broadcast_to(x0_normals, (len(offset), *x0_normals.shape)), axes], axis=2
    )  # (N, 2, p)
    reach0 = np.abs(np.einsum("nip,iq->npq", normals, g0)).sum(axis=2)  # (N, p)
    per_h = np.abs(np.einsum("nip,nia->npa", normals, axes)).sum(axis=2)  # (N, p)
    along = np.abs(np.einsum("ni,nip->np", offset, normals))
    need = (along - reach0) / per_h  # (N, p)
    h = np.maximum(need.max(axis=1, initial=0.0), 0.0)
    return 2.0 * h / (t * t)


def calibrate_a_max(
    p0: np.ndarray,
    v0: np.ndarray,
    truth_final: np.ndarray,
    target: float = 0.95,
    *,
    steps: int = 48,
    dt: float = DT,
    x0_generators=PAPER_X0,
    frame: str = "axis",
    heading: np.ndarray | None = None,
) -> float:
    """Smallest a_max whose inclusion at step ``steps`` reaches ``target`` on these instances
    (``frame``/``heading`` as in :func:`physics_gauge`)."""
    if not 0 < target <= 1:
        raise ValueError(f"physics target must be in (0, 1], got {target!r}")
    if len(p0) == 0:
        raise ValueError("a_max: auto needs calibration instances (validation tracks), found none")
    t = steps * dt
    turned = _frame_heading(frame, heading)
    need = np.sort(required_a_max(truth_final - p0 - v0 * t, t, x0_generators, turned))
    return float(need[math.ceil(target * len(need)) - 1] * (1 + 1e-9))


def sets_velocity(
    instances: pd.DataFrame,
    chunk_values: Mapping[str, np.ndarray],
    settings: SelectionSettings,
    dt: float,
) -> np.ndarray:
    """v₀ (N, 2) of the physics bound and the input anchor (``reachability.v0``): the instances'
    measured velocity, or the causal backward difference over ``v0_rows`` observed rows."""
    _, v0, _ = instance_arrays(instances)
    if settings.v0 == "measured" or len(instances) == 0:
        return v0
    past = np.stack([chunk_values[c][:, :2] for c in instances["chunk_id"]])
    return causal_velocity(past, settings.v0_rows, dt)


def resolve_a_max(
    settings: SelectionSettings,
    instances: pd.DataFrame,
    calibration_tracks: set,
    options: ReachabilityOptions,
) -> float:
    """The physics bound's a_max of a fold: ``physics.a_max``, or (``auto``) the smallest that
    reaches ``physics.target`` at the last step on the calibration tracks' instances."""
    if settings.a_max != "auto":
        return float(settings.a_max)
    cal = instances[instances["track_id"].isin(calibration_tracks)]
    p0, v0, truth = instance_arrays(cal)
    a = calibrate_a_max(
        p0,
        v0,
        truth[:, settings.steps - 1],
        settings.a_max_target,
        steps=settings.steps,
        dt=options.dt,
        x0_generators=np.asarray(options.x0_generators),
    )
    logger.info("physics a_max: auto → %.4f m/s² on %d calibration instances", a, len(cal))
    return a


def physics_sets(
    info: InstanceInfo,
    a_max: float,
    steps: int,
    options: ReachabilityOptions,
    settings: SelectionSettings,
    *,
    path: np.ndarray | None = None,
) -> list[Zonotope]:
    """The physics bound's zonotopes R₀ … R_S of one instance (drawn, and the predictor's), with the v₀ and
    frame of its gauges; ``path`` (S, 2): the centres' displacement from p₀ instead of v₀·t."""
    x0 = np.asarray(options.x0_generators, dtype=np.float64)
    turned = np.array([info.heading]) if settings.physics_frame == "heading" else None
    generators = physics_generators(
        steps, a_max, dt=options.dt, x0_generators=x0, heading=turned
    ).reshape(steps, 2, -1)
    if path is None:
        v0 = info.v0 if info.v0_sets is None else info.v0_sets
        path = v0[None, :] * (np.arange(1, steps + 1) * options.dt)[:, None]
    return [Zonotope(info.p0, x0)] + [
        Zonotope(info.p0 + d, g) for d, g in zip(path, generators, strict=True)
    ]


def fold_bounds(
    infos: list[InstanceInfo],
    truth: np.ndarray,
    a_max: float,
    options: ReachabilityOptions,
    settings: SelectionSettings,
    *,
    keep_sets: bool,
    paths: np.ndarray | None = None,
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, list[Zonotope] | None, np.ndarray]]:
    """The physics bound of a fold's instances (truth (N, S, 2)), computed for all at once: per
    instance (area (S,), inclusion (S,), gauge (S,), R₀ … R_S with ``keep_sets``, else None, the
    distance of its centres to the truth (S,)).
    ``paths`` (N, S, 2): the box centred on p₀ + these displacements instead of p₀ + v₀·t."""
    p0 = np.array([info.p0 for info in infos]).reshape(-1, 2)
    v0 = np.array([info.v0_sets for info in infos]).reshape(-1, 2)
    if paths is None:
        paths = v0[:, None, :] * (np.arange(1, truth.shape[1] + 1) * options.dt)[None, :, None]
    gauge, area = physics_gauge(
        p0,
        v0,
        truth,
        a_max,
        dt=options.dt,
        x0_generators=np.asarray(options.x0_generators),
        frame=settings.physics_frame,
        heading=np.array([info.heading for info in infos]),
        path=paths,
    )
    area = np.broadcast_to(area, gauge.shape)  # (S,) on the world axes, (N, S) by heading
    inside = gauge <= 1.0 + GAUGE_INSIDE_TOL
    error = np.linalg.norm(p0[:, None, :] + paths - truth, axis=-1)
    return [
        (
            area[j],
            inside[j],
            gauge[j],
            physics_sets(info, a_max, truth.shape[1], options, settings, path=paths[j])
            if keep_sets
            else None,
            error[j],
        )
        for j, info in enumerate(infos)
    ]
