"""Displacement errors of a point forecast, the field's ADE / FDE (docs/ethucy.md).

ADE: the mean over the predicted steps of the Euclidean distance between forecast and truth; FDE:
that distance at the last step. The forecast here is constant velocity from p₀ with the v₀ the
physics bound uses (``reachability.v0``), so the numbers compare with the published constant-velocity
baselines and with the box's centre line.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ped_pipeline.trajectories import base_track_ids

DISPLACEMENT_COLUMNS = ("place", "instances", "tracks", "ade", "fde")
MEAN_OF_PLACES = (
    "mean of places"  # the field's average: the unweighted mean of the per-scene values
)


def displacement_errors(predicted: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ADE and FDE (N,) of forecasts ``predicted`` against ``truth``, both (N, S, 2)."""
    if predicted.shape != truth.shape or predicted.ndim != 3 or predicted.shape[-1] != 2:
        raise ValueError(
            f"forecast and truth must both be (N, steps, 2), got {predicted.shape} and {truth.shape}"
        )
    distance = np.linalg.norm(predicted - truth, axis=-1)
    return distance.mean(axis=1), distance[:, -1]


def constant_velocity(p0: np.ndarray, v0: np.ndarray, steps: int, dt: float) -> np.ndarray:
    """The constant-velocity forecast p₀ + v₀·k·dt, k = 1 … ``steps``: (N, steps, 2)."""
    t = np.arange(1, steps + 1, dtype=np.float64) * dt
    return p0[:, None, :] + v0[:, None, :] * t[None, :, None]


def displacement_table(
    places: np.ndarray, track_ids: np.ndarray, ade: np.ndarray, fde: np.ndarray
) -> pd.DataFrame:
    """Mean ADE / FDE per place (:data:`DISPLACEMENT_COLUMNS`), sorted by place, then a last row
    :data:`MEAN_OF_PLACES`, the unweighted mean of the places' values (as the field averages its
    five scenes; its counts are the totals)."""
    frame = pd.DataFrame(
        {
            "place": np.asarray(places, dtype=object),
            "base": base_track_ids(track_ids),
            "ade": ade,
            "fde": fde,
        }
    )
    table = (
        frame.groupby("place", sort=True)
        .agg(
            instances=("ade", "size"),
            tracks=("base", "nunique"),
            ade=("ade", "mean"),
            fde=("fde", "mean"),
        )
        .reset_index()
    )
    if len(table):
        mean = {
            "place": MEAN_OF_PLACES,
            "instances": int(table["instances"].sum()),
            "tracks": int(table["tracks"].sum()),
            "ade": float(table["ade"].mean()),
            "fde": float(table["fde"].mean()),
        }
        table = pd.concat([table, pd.DataFrame([mean])], ignore_index=True)
    return table[list(DISPLACEMENT_COLUMNS)]


def displacement_markdown(table: pd.DataFrame, steps: int, dt: float) -> str:
    """The table as Markdown, with its horizon."""
    lines = [
        f"# Constant-velocity displacement errors over {steps} steps ({steps * dt:g} s)",
        "",
        "| place | instances | tracks | ADE (m) | FDE (m) |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {r.place} | {r.instances} | {r.tracks} | {r.ade:.3f} | {r.fde:.3f} |"
        for r in table.itertuples()
    ]
    return "\n".join(lines) + "\n"
