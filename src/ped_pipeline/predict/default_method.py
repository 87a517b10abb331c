"""The run's default method: the one with the smallest calibrated mean area at the run's level
on its train + validation tracks, the physics bound (the box) when nothing beats it
(docs/predict.md, "The default method").

The areas come from an inner cross-validation by track over those tracks
(``evaluation.inner_cv``, the tune pipeline's objective): every method of the run predicted with
history from the other inner folds, λ cross-conformal, the mean calibrated area at the final step.
The choice is made here from that gauge table; the intervals (track bootstrap, paired with the
box) say how sure it is.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import pandas as pd

from ped_pipeline.evaluation.bootstrap import calibration_summary
from ped_pipeline.evaluation.inner_cv import calibrated_mean_areas
from ped_pipeline.selection.settings import PHYSICS

# The choice table's columns (``default_method_table``, 08_reporting).
CHOICE_COLUMNS = (
    "method",
    "level",
    "step",
    "n",
    "tracks",
    "coverage",
    "mean_area",
    "mean_area_low",
    "mean_area_high",
    "ratio_to_box",
    "ratio_low",
    "ratio_high",
    "default",
)


@dataclass(frozen=True)
class DefaultMethod:
    """The choice: ``method`` at ``level``, and ``table`` (:data:`CHOICE_COLUMNS`, one row per
    method, smallest mean area first)."""

    method: str
    level: float
    table: pd.DataFrame

    def record(self) -> dict[str, Any]:
        """What the predictor folder keeps (``default_method.json``)."""
        return {
            "method": self.method,
            "level": self.level,
            "rule": "smallest calibrated mean area at the final step, inner CV by track over "
            "the train + validation tracks; the box (physics) unless a method is smaller",
            "table": self.table.to_dict("records"),
        }


def smallest_method(areas: pd.DataFrame, box: str = PHYSICS) -> str:
    """The method of ``areas`` (method, mean_area) with the smallest finite mean area; ``box``
    where it is in ``areas`` and no method is strictly smaller."""
    finite = areas[areas["mean_area"].map(math.isfinite)]
    if finite.empty:
        return box
    best = finite.loc[finite["mean_area"].idxmin()]
    beaten = finite[finite["method"] == box]
    if len(beaten) and not best["mean_area"] < beaten["mean_area"].iloc[0]:
        return box
    return str(best["method"])


def choose_default_method(
    gauges: pd.DataFrame,
    level: float,
    methods: Sequence[str] | None = None,
    *,
    resamples: int = 1000,
    interval: float = 0.90,
    seed: int = 42,
) -> DefaultMethod:
    """The default method from an inner CV's gauge table (``inner_cv.inner_cv_gauges``), among
    ``methods`` (None: every method of the table): :func:`smallest_method` of
    ``inner_cv.calibrated_mean_areas`` at ``level``, with the ``interval`` bounds of each mean
    area and of its ratio to the box (``bootstrap.calibration_summary``, final step)."""
    if methods is not None:
        gauges = gauges[gauges["method"].isin(list(methods))]
    if gauges.empty:  # no instance on the train + validation tracks: nothing beats the box
        empty = pd.DataFrame({c: pd.Series(dtype=object) for c in CHOICE_COLUMNS})
        return DefaultMethod(PHYSICS, float(level), empty)
    areas = calibrated_mean_areas(gauges, [level])
    chosen = smallest_method(areas)
    step = int(areas["step"].iloc[0])
    summary = calibration_summary(
        gauges[gauges["step"] == step],
        [level],
        resamples=resamples,
        interval=interval,
        seed=seed,
        interval_steps=[step],
    ).set_index("method")
    table = areas.assign(
        mean_area_low=areas["method"].map(summary["mean_area_low"]),
        mean_area_high=areas["method"].map(summary["mean_area_high"]),
        ratio_to_box=areas["method"].map(summary["area_ratio_to_physics"]),
        ratio_low=areas["method"].map(summary["area_ratio_low"]),
        ratio_high=areas["method"].map(summary["area_ratio_high"]),
        default=areas["method"] == chosen,
    )
    table = table.sort_values("mean_area", kind="stable").reset_index(drop=True)
    return DefaultMethod(chosen, float(level), table[list(CHOICE_COLUMNS)])
