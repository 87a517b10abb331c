"""The row schema of ``reachable_sets``: one row per instance × method (docs/runs.md), and the
order of the rows (instances as evaluated, methods as listed)."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
import pandas as pd

from ped_pipeline.reachability import ReachabilityResult, Zonotope
from ped_pipeline.reachability.zonotope import GAUGE_INSIDE_TOL

from .context import InstanceInfo
from .fallback import OK


def set_metrics(
    result: ReachabilityResult, truth: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Area (S,), inclusion (S,) and gauge (S,) of R_1 … R_S against the truth k = 1 … S steps
    after p₀; inclusion is gauge ≤ 1 (up to the round-off slack of ``contains``)."""
    gauge, area = result.gauges(truth)
    return area, gauge <= 1.0 + GAUGE_INSIDE_TOL, gauge


def centre_error(result: ReachabilityResult, truth: np.ndarray) -> np.ndarray:
    """Distance (S,) of the centre of R_1 … R_S to the truth k = 1 … S steps after p₀, m."""
    centres = np.stack([r.center for r in result.sets[1 : len(truth) + 1]])
    return np.linalg.norm(centres - truth, axis=-1)


def result_row(
    info: InstanceInfo,
    method: str,
    *,
    status: str,
    reason: str | None,
    k_selected: int,
    k_used: int,
    dropped: int,
    t_cols: int,
    w_share: float,
    area: np.ndarray,
    inside: np.ndarray,
    gauge: np.ndarray,
    centre_error: np.ndarray,
    seconds: float,
    a_max: float = math.nan,
) -> dict:
    """One row of ``reachable_sets`` (its columns, in order). ``centre_error`` (S,): the distance
    of R_k's centre to the truth, m (the centre's displacement error, ADE / FDE)."""
    return {
        "instance_id": info.instance_id,
        "chunk_id": info.chunk_id,
        "track_id": info.track_id,
        "intersection": info.intersection,
        "fold": info.fold,
        "method": method,
        "status": status,
        "fallback_reason": reason,
        "label": info.label,
        "k_selected": int(k_selected),
        "k_chunks": int(k_used),
        "dropped_no_continuation": int(dropped),
        "T": int(t_cols),
        "w_share": float(w_share),
        "final_area": float(area[-1]),
        "included_final": bool(inside[-1]),
        "area_per_step": [float(a) for a in area],
        "inclusion_per_step": [bool(b) for b in inside],
        "gauge_per_step": [float(g) for g in gauge],
        "centre_error_per_step": [float(e) for e in centre_error],
        "time_s": float(seconds),
        "a_max": float(a_max),
    }


def physics_row(
    info: InstanceInfo,
    method: str,
    bound: tuple[np.ndarray, np.ndarray, np.ndarray, list[Zonotope] | None, np.ndarray],
    a_max: float,
) -> dict:
    """The physics bound's row of an instance: ``bound`` is (area, inclusion, gauge, R₀ … R_S or
    None, centre error); the sets, when given, in a ``sets`` column."""
    area, inside, gauge, sets, error = bound
    row = result_row(
        info,
        method,
        status=OK,
        reason=None,
        k_selected=0,
        k_used=0,
        dropped=0,
        t_cols=0,
        w_share=math.nan,
        area=area,
        inside=inside,
        gauge=gauge,
        centre_error=error,
        seconds=0.0,
        a_max=a_max,
    )
    return row if sets is None else {**row, "sets": sets}


def ordered_rows(
    rows: pd.DataFrame, evaluated: pd.DataFrame, methods: Iterable[str]
) -> pd.DataFrame:
    """``rows`` by instance (the order of ``evaluated``), then method (the order of ``methods``)."""
    if rows.empty:
        return rows
    order = {m: i for i, m in enumerate(methods)}
    position = dict(zip(evaluated["instance_id"], range(len(evaluated)), strict=True))
    rows = rows.assign(_i=rows["instance_id"].map(position), _m=rows["method"].map(order))
    return rows.sort_values(["_i", "_m"]).drop(columns=["_i", "_m"]).reset_index(drop=True)
