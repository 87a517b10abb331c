"""A figure of predictions: the observed track and the reachable sets over the intersection's
regions (the regions drawn as in the evaluation's scenario figures)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from ped_pipeline.evaluation.figures import color, draw_regions, name

from .observed import Observed
from .result import MethodPrediction

PLOT_TIMES = (1.0, 2.0, 3.0, 4.8)  # s: the sets drawn (the last one bold)


def prediction_figure(
    observed: Sequence[Observed],
    predictions: Sequence[MethodPrediction],
    regions: Mapping[str, Mapping],
    *,
    times: Sequence[float] = PLOT_TIMES,
    columns: int = 3,
    window: float = 10.0,
) -> Figure:
    """One panel per pedestrian: its intersection's regions, the observed track (solid, a dot at
    the last sample) and each method's sets at ``times`` (outlines, the last one bold)."""
    rows = max(1, math.ceil(len(observed) / columns))
    width = min(columns, max(1, len(observed)))
    figure = Figure(figsize=(5.2 * width, 5.2 * rows), layout="constrained")
    axes = np.atleast_1d(figure.subplots(rows, width, squeeze=False)).ravel()
    for ax, item in zip(axes, observed, strict=False):
        mine = [p for p in predictions if p.pedestrian == item.pedestrian]
        where = mine[0].intersection if mine else item.intersection
        draw_regions(ax, regions.get(where) if where else None)
        points = [item.past[:, :2]]
        for i, p in enumerate(mine):
            shown = [s for s in p.sets if any(abs(s.t - t) < 0.051 for t in times)]
            for j, s in enumerate(shown):
                last = j == len(shown) - 1
                for part in s.parts:  # a union method's set: each convex part's outline
                    ax.add_patch(
                        part.patch(fill=False, ec=color(p.method, i), lw=1.8 if last else 0.9)
                    )
                points.append(s.vertices)
            final = p.sets[-1].area if p.sets else math.nan
            status = "" if p.status == "ok" else f" ({p.status.split(':')[0]})"
            ax.plot(
                [], [], color=color(p.method, i), label=f"{name(p.method)}: {final:.0f} m²{status}"
            )
        ax.plot(item.past[:, 0], item.past[:, 1], color="k", lw=1.8, label="observed")
        ax.plot(*item.p0, marker="o", color="k", ms=4)
        xy = np.vstack(points)
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        span, centre = max(hi - lo) / 2 + window / 4, (lo + hi) / 2
        ax.set_xlim(centre[0] - span, centre[0] + span)
        ax.set_ylim(centre[1] - span, centre[1] + span)
        ax.set_aspect("equal")
        calibration = mine[0].calibration if mine else ""
        new = " (new intersection)" if mine and mine[0].new_intersection else ""
        ax.set_title(f"{item.pedestrian} at {where}{new} ({calibration})", fontsize=9)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.legend(fontsize=6, loc="best")
    for ax in axes[len(observed) :]:
        ax.set_axis_off()
    figure.suptitle("sets at " + ", ".join(f"{t:g}" for t in times) + " s (the last one bold)")
    return figure
