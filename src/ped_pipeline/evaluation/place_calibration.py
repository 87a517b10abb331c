"""The run's calibration, read per place (scene or intersection): coverage and mean calibrated area
of every method at each level, at one step (docs/ethucy.md).

The λ are the run's (``calibration``, docs/calibration.md): with leave-one-place-out folds a place's
λ come from the other places' gauges only, so each place's coverage is that of a new place. The
coverage interval resamples the place's tracks with λ fixed: how far that coverage could move with
other pedestrians of the same place.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from .calibration import apply_calibration, gauge_table

PLACE_COLUMNS = (
    "place",
    "method",
    "level",
    "step",
    "instances",
    "tracks",
    "coverage",
    "coverage_low",
    "coverage_high",
    "mean_area",
    "area_ratio_to_physics",
)


def calibration_by_place(  # noqa: PLR0913 (the calibration's settings, by name)
    reachable_sets: pd.DataFrame,
    lambdas: pd.DataFrame,
    levels: Sequence[float],
    step: int,
    *,
    per_fold: bool,
    resamples: int = 1000,
    interval: float = 0.90,
    seed: int = 42,
) -> pd.DataFrame:
    """One row per place × method × level (:data:`PLACE_COLUMNS`) at ``step``.

    ``reachable_sets``: the calibrated rows (with their ``intersection``, the place); ``per_fold``:
    each row takes its fold's λ (cross-conformal) or the split-conformal one, as
    :func:`~.calibration.apply_calibration`. ``area_ratio_to_physics``: the method's mean
    calibrated area over the physics bound's at the same place and level.
    """
    wanted = lambdas[
        np.isclose(lambdas["level"].to_numpy(dtype=float)[:, None], list(levels)).any(axis=1)
        & (lambdas["step"] == step).to_numpy()
    ]
    if reachable_sets.empty or wanted.empty:  # nothing calibrated (docs/calibration.md)
        return pd.DataFrame({c: pd.Series(dtype=object) for c in PLACE_COLUMNS})
    gauges = gauge_table(reachable_sets)
    gauges = gauges[gauges["step"] == step]
    place_of = reachable_sets.drop_duplicates("instance_id").set_index("instance_id")
    rows = apply_calibration(gauges, wanted, per_fold=per_fold)
    rows["place"] = place_of["intersection"].reindex(rows["instance_id"]).to_numpy()
    rng = np.random.default_rng(seed)
    out = []
    for (place, method, level), group in rows.groupby(["place", "method", "level"], sort=True):
        low, high = coverage_interval(group, resamples, interval, rng)
        out.append(
            {
                "place": place,
                "method": method,
                "level": float(level),
                "step": int(step),
                "instances": len(group),
                "tracks": group["base_track"].nunique(),
                "coverage": float(group["covered"].mean()),
                "coverage_low": low,
                "coverage_high": high,
                "mean_area": float(group["calibrated_area"].mean()),
            }
        )
    table = pd.DataFrame(out)
    physics = table[table["method"] == "physics"].set_index(["place", "level"])["mean_area"]
    reference = physics.reindex(pd.MultiIndex.from_frame(table[["place", "level"]])).to_numpy()
    with np.errstate(invalid="ignore", divide="ignore"):
        table["area_ratio_to_physics"] = table["mean_area"].to_numpy() / reference
    return table[list(PLACE_COLUMNS)]


def coverage_interval(
    group: pd.DataFrame, resamples: int, interval: float, rng: np.random.Generator
) -> tuple[float, float]:
    """The ``interval`` bounds of the coverage over resamples of the group's tracks (λ fixed)."""
    per_track = group.groupby("base_track")["covered"].agg(["sum", "size"])
    counts = rng.multinomial(len(per_track), np.full(len(per_track), 1 / len(per_track)), resamples)
    coverage = (counts @ per_track["sum"].to_numpy()) / (counts @ per_track["size"].to_numpy())
    tail = (1 - interval) / 2
    return float(np.quantile(coverage, tail)), float(np.quantile(coverage, 1 - tail))


def place_markdown(table: pd.DataFrame) -> str:
    """The table as Markdown: per place, each method's coverage [interval] and area ratio."""
    if table.empty:
        return "# Calibration per place\n\nnothing calibrated\n"
    step = int(table["step"].iloc[0])
    levels = sorted(table["level"].unique())
    head = " | ".join(f"{q:.0%}: coverage [90 % interval]; area ÷ physics" for q in levels)
    lines = [
        f"# Calibration per place (step {step})",
        "",
        "Physics: its mean calibrated area in m². n: instances / tracks.",
        "",
        f"| place | method | n | {head} |",
        "|---|---|---|" + "---|" * len(levels),
    ]
    for (place, method), group in table.groupby(["place", "method"], sort=True):
        cells = []
        for q in levels:
            r = group[group["level"] == q].iloc[0]
            size = (
                f"{r['mean_area']:.1f} m²"
                if method == "physics"
                else f"{r['area_ratio_to_physics']:.2f}"
            )
            cells.append(
                f"{100 * r['coverage']:.1f} [{100 * r['coverage_low']:.1f}, "
                f"{100 * r['coverage_high']:.1f}]; {size}"
            )
        first = group.iloc[0]
        lines.append(
            f"| {place} | {method} | {first['instances']} / {first['tracks']} | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines) + "\n"
