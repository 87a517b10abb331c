"""The calibration report (docs/calibration.md): the summary as Markdown, the coverage-area figure,
the reachability stage's report (:func:`calibration_report`) and Table I at equal coverage."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .bootstrap import REFERENCE, SUMMARY_COLUMNS, calibration_summary
from .calibration import (
    LAMBDA_COLUMNS,
    PER_STEP,
    PREDICTOR_FOLDS,
    WHOLE_PATH,
    CalibrationSettings,
    apply_calibration,
    calibrate,
    gauge_table,
)
from .figures import color, name

NOT_CALIBRATABLE = "not calibratable: no validation or no test instances"


def summary_markdown(summary: pd.DataFrame) -> str:
    """The calibration summary as a Markdown table (coverage in %, areas in m², 90 % intervals;
    "path 1…k": the share inside at every step up to this one)."""
    head = ["method", "level", "step", "n", "coverage", "path 1…k", "mean area (m²)"]
    head += ["median area (m²)", "area ÷ physics"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in summary.to_dict("records"):
        cells = [
            str(r["method"]),
            f"{100 * r['level']:g} %",
            str(r["step"]),
            str(r["n"]),
            f"{100 * r['coverage']:.1f} % [{100 * r['coverage_low']:.1f}, "
            f"{100 * r['coverage_high']:.1f}]",
            f"{100 * r['path_coverage']:.1f} % [{100 * r['path_coverage_low']:.1f}, "
            f"{100 * r['path_coverage_high']:.1f}]",
            f"{r['mean_area']:.2f} [{r['mean_area_low']:.2f}, {r['mean_area_high']:.2f}]",
            f"{r['median_area']:.2f}",
            f"{r['area_ratio_to_physics']:.3f} [{r['area_ratio_low']:.3f}, "
            f"{r['area_ratio_high']:.3f}]",
        ]
        if not r["calibratable"]:
            cells[4] += " (not calibratable)"
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------- figure
def reference_curve(
    gauges: pd.DataFrame,
    step: int,
    *,
    method: str = REFERENCE,
    levels: Sequence[float] = tuple(np.round(np.arange(0.50, 0.996, 0.005), 3)),
    calibration: pd.DataFrame | None = None,
    target: str = PER_STEP,
) -> pd.DataFrame:
    """Coverage and mean calibrated area of one method at one step over a grid of levels,
    calibrated as :func:`calibrate` does (level, coverage, mean_area; ∞ where not calibratable;
    ``target`` ``whole_path``: λ from the method's gauges at every step)."""

    def rows_of(table: pd.DataFrame) -> pd.DataFrame:
        pick = table["method"] == method
        return table[pick & (table["step"] == step)] if target == PER_STEP else table[pick]

    cal = None if calibration is None else rows_of(calibration)
    _, rows = calibrate(rows_of(gauges), levels, calibration=cal, target=target)
    return (
        rows[rows["step"] == step]
        .groupby("level")
        .agg(coverage=("covered", "mean"), mean_area=("calibrated_area", "mean"))
        .reset_index()
    )


def _error_bars(rows: pd.DataFrame, column: str) -> np.ndarray:
    """(2, m) distances from the point to its interval's low and high ends (matplotlib's form)."""
    point = rows[column].to_numpy()
    return np.abs(rows[[f"{column}_low", f"{column}_high"]].to_numpy().T - point)


def coverage_area_figure(
    summary: pd.DataFrame,
    reference: pd.DataFrame,
    step: int,
    *,
    dt: float = 0.1001,
    title: str = "",
) -> Figure:
    """Mean calibrated area at ``step`` (log scale) against coverage: every method of
    ``summary`` at its levels, with the 90 % intervals as error bars, and ``reference``
    (:func:`reference_curve`, the physics bound calibrated the same way) as the curve to beat."""
    fig = Figure(figsize=(7.0, 4.8))
    ax = fig.subplots()
    curve = reference[np.isfinite(reference["mean_area"])]
    ax.plot(
        100 * curve["coverage"],
        curve["mean_area"],
        color=color(REFERENCE),
        lw=1.5,
        label=f"{name(REFERENCE)} (all levels)",
    )
    at = summary[(summary["step"] == step) & np.isfinite(summary["mean_area"])]
    for i, (method, group) in enumerate(at.groupby("method", sort=False)):
        rows = group.sort_values("level")
        ax.errorbar(
            100 * rows["coverage"],
            rows["mean_area"],
            xerr=100 * _error_bars(rows, "coverage"),
            yerr=_error_bars(rows, "mean_area"),
            fmt="o-" if method != REFERENCE else "s",
            ms=4,
            lw=1,
            capsize=2,
            color=color(method, i),
            label=name(method),
        )
    ax.set_yscale("log")
    ax.set_xlabel("calibrated coverage (%)")
    ax.set_ylabel(f"mean calibrated area at {step * dt:.1f} s (m²)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"Calibrated sets at {step * dt:.1f} s: area against coverage")
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------------- report
@dataclass(frozen=True)
class CalibrationReport:
    """What :func:`calibration_report` gives the reachability stage (its datasets in brackets).

    Attributes:
        lambdas: λ per method, level, step and fold, :data:`LAMBDA_COLUMNS` (``calibration``).
        summary: pooled over folds, :data:`SUMMARY_COLUMNS` (``calibration_summary``).
        markdown: the notes and the summary at the report steps (``calibration_summary_markdown``).
        metrics: MLflow metrics ``{key: {"value", "step"}}`` (``calibration_metrics``).
        figure: the coverage-area figure at the last report step (``calibration_figure``).
    """

    lambdas: pd.DataFrame
    summary: pd.DataFrame
    markdown: str
    metrics: dict
    figure: Figure


def calibration_report(
    reachable_sets: pd.DataFrame,
    settings: CalibrationSettings,
    *,
    cross_validated: bool,
    report_steps: Mapping[str, int],
    calibration_sets: pd.DataFrame | None = None,
    notes: Sequence[str] = (),
    dt: float = 0.1001,
) -> CalibrationReport:
    """λ table, summary (:data:`SUMMARY_COLUMNS`), its Markdown, MLflow metrics and the
    coverage-area figure (:class:`CalibrationReport`).

    ``cross_validated``: cross-conformal over the CV folds of ``reachable_sets``. Otherwise split
    conformal on ``calibration_sets`` (``folds.calibration_plan``: rows with a ``split`` column,
    train-only history): λ from its ``validation`` rows (fold :data:`SPLIT_FOLD`), applied to its
    ``test`` rows; ``reachable_sets`` is not read. Without validation or test rows nothing is
    calibrated: the tables are empty and the Markdown says :data:`NOT_CALIBRATABLE`.
    ``report_steps``: {"4.8s": 48, …}, the steps with intervals and metrics (the last one is the
    figure's). ``notes`` are printed above the table (e.g. the encoder caveat). Metrics:
    ``<method>.area_<level %>`` (mean calibrated area), ``.coverage_<level %>``,
    ``.path_coverage_<level %>`` (inside at every step up to it) and ``.lambda_<level %>`` (fold
    ``all`` or ``validation``) at the last report step. ``settings.target``: λ per step, or one
    λ for the whole path (``whole_path``).
    """
    step = max(report_steps.values())
    lines = ["# Calibrated reachable sets (docs/calibration.md)", ""]
    lines += [f"- {note}" for note in notes]
    calibration = None
    if cross_validated:
        gauges = gauge_table(reachable_sets)
        lines.append("- cross-conformal over the CV folds (fold f's λ from the other folds)")
    else:
        sets = calibration_sets if calibration_sets is not None else pd.DataFrame()
        split = sets["split"] if "split" in sets.columns else pd.Series(dtype=object)
        if not ((split == "validation").any() and (split == "test").any()):
            lines.append(
                f"- **{NOT_CALIBRATABLE}**: without `reachability.cv_folds`, λ comes from the "
                "validation tracks' instances and is applied to the test tracks' instances."
            )
            fig = Figure(figsize=(7.0, 4.8))
            fig.subplots().text(0.5, 0.5, NOT_CALIBRATABLE, ha="center", va="center")
            empty = pd.DataFrame({c: pd.Series(dtype=object) for c in SUMMARY_COLUMNS})
            lambdas = pd.DataFrame({c: pd.Series(dtype=object) for c in LAMBDA_COLUMNS})
            return CalibrationReport(lambdas, empty, "\n".join(lines) + "\n", {}, fig)
        gauges = gauge_table(sets[split == "test"])
        calibration = gauge_table(sets[split == "validation"])
        lines.append(
            f"- split conformal: λ from {calibration['instance_id'].nunique()} instances of "
            f"{calibration['base_track'].nunique()} validation tracks, applied to "
            f"{gauges['instance_id'].nunique()} test instances; both predicted with train-only "
            "history and cluster spaces refitted on train (fold `validation`)"
        )
    lines.append(
        "- one λ for the whole path (`calibration.target: whole_path`): an instance's gauge is its "
        "largest over the steps, so the share of paths inside at every step is targeted"
        if settings.target == WHOLE_PATH
        else "- λ per step (`calibration.target: per_step`): coverage is targeted at each step; "
        '"path 1…k" is the share inside at every step up to k (lower)'
    )
    lambdas, _ = calibrate(gauges, settings.levels, calibration=calibration, target=settings.target)
    summary = calibration_summary(
        gauges,
        settings.levels,
        calibration=calibration,
        resamples=settings.resamples,
        interval=settings.interval,
        seed=settings.seed,
        interval_steps=sorted(report_steps.values()),
        target=settings.target,
    )
    shown = summary[summary["step"].isin(report_steps.values())]
    lines += ["", summary_markdown(shown)]
    metrics: dict = {}
    overall = lambdas[lambdas["fold"].isin(PREDICTOR_FOLDS) & (lambdas["step"] == step)]
    for r in summary[summary["step"] == step].to_dict("records"):
        tag = f"{r['method']}.{{}}_{100 * r['level']:g}"
        for key, column in (
            ("area", "mean_area"),
            ("coverage", "coverage"),
            ("path_coverage", "path_coverage"),
        ):
            value = r[column]
            if math.isfinite(value):
                metrics[tag.format(key)] = {"value": float(value), "step": 0}
    for r in overall.to_dict("records"):
        if math.isfinite(r["lambda"]):
            metrics[f"{r['method']}.lambda_{100 * r['level']:g}"] = {
                "value": float(r["lambda"]),
                "step": 0,
            }
    curve = reference_curve(gauges, step, calibration=calibration, target=settings.target)
    fig = coverage_area_figure(summary, curve, step, dt=dt)
    return CalibrationReport(lambdas, summary, "\n".join(lines) + "\n", metrics, fig)


def equal_coverage_table(
    reachable_sets: pd.DataFrame,
    lambdas: pd.DataFrame,
    level: float,
    step: int,
    *,
    per_fold: bool = True,
) -> pd.DataFrame:
    """Table I's average rows at equal coverage: per method, over all instances and per
    intersection, the mean and median area at ``step`` with every set scaled by its fold's λ at
    ``level`` (``per_fold``, cross-conformal; else the split conformal λ of fold ``validation``),
    and the share of instances covered (``scope, method, n, coverage, mean_area, median_area``).
    No conditioned mean: calibration is marginal, no guarantee per label."""
    columns = ["scope", "method", "level", "n", "coverage", "mean_area", "median_area"]
    chosen = lambdas[np.isclose(lambdas["level"].astype(float), level)] if len(lambdas) else lambdas
    if chosen.empty:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in columns})
    gauges = gauge_table(reachable_sets)
    rows = apply_calibration(gauges[gauges["step"] == step], chosen, per_fold=per_fold)
    where = dict(zip(reachable_sets["instance_id"], reachable_sets["intersection"], strict=False))
    rows["intersection"] = rows["instance_id"].map(where)
    out = []
    scopes = [("all", rows)] + [(str(k), g) for k, g in rows.groupby("intersection", sort=True)]
    for scope, group in scopes:
        for method, g in group.groupby("method", sort=False):
            out.append(
                {
                    "scope": scope,
                    "method": method,
                    "level": float(level),
                    "n": len(g),
                    "coverage": float(g["covered"].mean()),
                    "mean_area": float(g["calibrated_area"].mean()),
                    "median_area": float(g["calibrated_area"].median()),
                }
            )
    return pd.DataFrame(out, columns=columns)


def equal_coverage_markdown(table: pd.DataFrame, step: int, dt: float = 0.1001) -> str:
    """The equal-coverage Table I as Markdown (areas in m² at ``step``, coverage in %)."""
    if table.empty:
        return f"# Table I at equal coverage\n\n{NOT_CALIBRATABLE}\n"
    level = 100 * float(table["level"].iloc[0])
    lines = [
        f"# Table I at equal coverage ({level:g} %, final sets at {step * dt:.1f} s)",
        "",
        "Every set scaled by its method's calibrated λ (cross-conformal with CV, split conformal"
        " on the validation tracks without; docs/calibration.md); no conditioned mean"
        " (calibration is marginal).",
        "",
        "| scope | method | n | coverage | mean area (m²) | median area (m²) |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['scope']} | {r['method']} | {r['n']} | {100 * r['coverage']:.1f} % | "
        f"{r['mean_area']:.2f} | {r['median_area']:.2f} |"
        for r in table.to_dict("records")
    ]
    return "\n".join(lines) + "\n"
