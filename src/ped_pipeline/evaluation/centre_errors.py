"""Displacement errors of every method's set centres (docs/calibration.md, "Learned centre").

A calibrated set is scaled about its centre, so the centre's distance to the truth drives its
size. Per method: ADE (the mean over instances and steps 1 … S of ‖centre of R_k − truth_k‖) and
FDE (that distance at step S), from the ``centre_error_per_step`` column of ``reachable_sets``,
beside the physics bound's centre, constant velocity p₀ + v₀·k·dt.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ped_pipeline.selection.settings import PHYSICS, method_label

CENTRE_ERROR_COLUMNS = ("method", "instances", "ade", "fde", "ade_ratio", "fde_ratio")


def centre_errors(rows: pd.DataFrame, reference: str = PHYSICS) -> pd.DataFrame:
    """ADE / FDE (m) per method of ``rows`` (``reachable_sets`` columns), in the rows' method
    order, with their ratios to ``reference``'s over the same instances (NaN without it)."""
    missing = {"method", "instance_id", "centre_error_per_step"} - set(rows.columns)
    if missing:
        raise ValueError(f"reachable sets lack columns {sorted(missing)} (centre errors)")
    table = []
    for method, group in rows.groupby("method", sort=False):
        error = np.stack(group["centre_error_per_step"].to_numpy())  # (N, S)
        table.append(
            {
                "method": method,
                "instances": len(group),
                "ade": float(error.mean()),
                "fde": float(error[:, -1].mean()),
            }
        )
    out = pd.DataFrame(table, columns=CENTRE_ERROR_COLUMNS[:4])
    base = out.set_index("method")
    for column in ("ade", "fde"):
        scale = base[column].get(reference, np.nan)
        out[f"{column}_ratio"] = out[column] / scale
    return out[list(CENTRE_ERROR_COLUMNS)]


def centre_errors_markdown(table: pd.DataFrame, steps: int, dt: float, rows_note: str) -> str:
    """The table as Markdown, with its horizon and which rows it scores (``rows_note``)."""
    lines = [
        f"# Displacement errors of the set centres over {steps} steps ({steps * dt:g} s)",
        "",
        f"{rows_note}. Ratios: to the physics bound's centre (constant velocity).",
        "",
        "| method | instances | ADE (m) | FDE (m) | ADE ÷ CV | FDE ÷ CV |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {method_label(r.method)} | {r.instances} | {r.ade:.3f} | {r.fde:.3f} | "
        f"{r.ade_ratio:.3f} | {r.fde_ratio:.3f} |"
        for r in table.itertuples()
    ]
    return "\n".join(lines) + "\n"
