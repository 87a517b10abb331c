"""Coverage where it matters: the run's calibration read per context group, and Mondrian λ
(docs/calibration.md, "Coverage per context group").

Every calibrated instance takes the context of its observed chunk (``chunk_context``, docs/data.md:
the instance id is that chunk's id); an instance without a context row is ``unknown`` in every
column, a value of its own, counted. A *group* is one combination of the grouping columns
(``calibration.groups``, by default signal state × motion).

* Pooled (the default, ``calibration.mondrian: null``): the run's λ, one per method, level, step
  and fold, read per group.
* Mondrian (``calibration.mondrian: [columns]``): λ per group from that group's calibration gauges
  alone, by the same conformal code (:func:`~.calibration.split_conformal` /
  :func:`~.calibration.cross_conformal` on the group's rows), applied to the group's test or
  out-of-fold instances. Where the group has too few gauges for the level (⌈(n+1)q⌉ > n, λ = ∞),
  it takes the pooled λ of that method, level, step and fold instead (``fallback`` in its rows).

Per group, method and level at the final step: coverage with its interval over resamples of the
group's tracks, λ fixed (as per place, :mod:`.place_calibration`), the instance count and the mean
calibrated area. A group with at least ``flag_min_instances`` instances whose coverage is more than
``flag_shortfall`` under its level is *flagged* (the run summary prints it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ped_pipeline.trajectories.context import UNKNOWN

from .calibration import (
    LAMBDA_COLUMNS,
    PER_STEP,
    RANK_SLACK,
    SPLIT_FOLD,
    CalibrationSettings,
    apply_calibration,
    calibrate,
    checked_gauges,
    conformal_rank,
    cross_conformal,
    gauge_table,
    split_conformal,
)
from .place_calibration import coverage_interval

POOLED = "pooled"
MONDRIAN = "mondrian"
GROUP = "group"  # the label of a group: its columns' values joined by GROUP_SEPARATOR
GROUP_SEPARATOR = "/"
GROUP_COVERAGE_COLUMNS = (
    "scheme",
    GROUP,
    "method",
    "level",
    "step",
    "instances",
    "tracks",
    "coverage",
    "coverage_low",
    "coverage_high",
    "mean_area",
    "fallback",
    "flagged",
)
MONDRIAN_LAMBDA_COLUMNS = (GROUP, *LAMBDA_COLUMNS, "fallback")


# ---------------------------------------------------------------------------------- the join
def instance_groups(
    instance_ids: pd.Series, chunk_context: pd.DataFrame, columns: Sequence[str]
) -> tuple[pd.Series, dict]:
    """Each instance's group label (index: the instance ids, unique), from its observed chunk's
    row of ``chunk_context`` (instance id = chunk id), and the counts: instances, those without a
    context row (``unknown`` in every column) and the instances per value of every column."""
    missing = set(columns) - set(chunk_context.columns)
    if missing:
        raise ValueError(
            f"calibration.groups / calibration.mondrian name columns {sorted(missing)} that "
            f"chunk_context lacks (it has {sorted(chunk_context.columns)})"
        )
    ids = pd.Index(pd.unique(instance_ids.to_numpy()))
    context = chunk_context.drop_duplicates("chunk_id").set_index("chunk_id")
    joined = context.reindex(ids)[list(columns)]
    no_row = int(joined.isna().all(axis=1).sum()) if len(columns) else 0
    values = joined.astype(object).where(joined.notna(), UNKNOWN).astype(str)
    label = values.agg(GROUP_SEPARATOR.join, axis=1) if len(columns) else pd.Series("all", ids)
    counts = {
        "instances": len(ids),
        "without_context_row": no_row,
        "values": {c: values[c].value_counts().sort_index().to_dict() for c in columns},
    }
    return pd.Series(label.to_numpy(dtype=object), index=ids, name=GROUP), counts


# ---------------------------------------------------------------------------------- Mondrian λ
def mondrian_lambdas(
    gauges: pd.DataFrame,
    groups: pd.Series,
    levels: Sequence[float],
    *,
    calibration: pd.DataFrame | None = None,
    target: str = PER_STEP,
) -> pd.DataFrame:
    """λ per group of the instances of ``gauges`` (:data:`MONDRIAN_LAMBDA_COLUMNS`):
    cross-conformal over the folds of the group's rows of ``gauges``, or split conformal from the
    group's rows of ``calibration``; ``groups``: instance id → group label. Where a group's λ is
    ∞ (too few gauges for the level, none included) it is the pooled λ (the same conformal code on
    all gauges) and ``fallback`` is true; ``n`` and ``rank`` stay the group's."""
    gauges = checked_gauges(gauges)
    source = gauges if calibration is None else checked_gauges(calibration)
    conformal = cross_conformal if calibration is None else split_conformal
    pooled = conformal(source, levels, target=target)
    label = _labels(groups, source)
    tables = [
        conformal(rows, levels, target=target).assign(**{GROUP: group})
        for group, rows in source.groupby(label, sort=True)
    ]
    for group in sorted(set(_labels(groups, gauges)) - set(label)):  # no calibration gauge
        rank = [conformal_rank(0, q) for q in pooled["level"]]
        tables.append(pooled.assign(**{GROUP: group, "n": 0, "rank": rank, "lambda": np.inf}))
    table = pd.concat(tables, ignore_index=True)
    key = ["method", "level", "step", "fold"]
    pooled_lambda = table[key].merge(pooled, on=key, how="left")["lambda"].to_numpy()
    fallback = np.isinf(table["lambda"].to_numpy())
    table["lambda"] = np.where(fallback, pooled_lambda, table["lambda"].to_numpy())
    table["fallback"] = fallback
    return table[list(MONDRIAN_LAMBDA_COLUMNS)]


def _labels(groups: pd.Series, gauges: pd.DataFrame) -> np.ndarray:
    """The group label of every row of ``gauges``; an instance without one stops the run."""
    label = groups.reindex(gauges["instance_id"]).to_numpy(dtype=object)
    if pd.isna(label).any():
        raise ValueError(
            f"no context group for instance {gauges['instance_id'][pd.isna(label)].iloc[0]}"
        )
    return label


def apply_mondrian(
    gauges: pd.DataFrame, groups: pd.Series, lambdas: pd.DataFrame, *, per_fold: bool
) -> pd.DataFrame:
    """The calibrated rows of ``gauges`` (:func:`~.calibration.apply_calibration`), each instance
    with its group's λ (:func:`mondrian_lambdas`) and that λ's ``fallback``."""
    gauges = checked_gauges(gauges)
    gauges = gauges.assign(**{GROUP: _labels(groups, gauges)})
    parts = []
    for group, rows in gauges.groupby(GROUP, sort=True):
        own = lambdas[lambdas[GROUP] == group]
        calibrated = apply_calibration(rows, own.drop(columns=GROUP), per_fold=per_fold)
        flags = own.set_index(["method", "level", "step", "fold"])["fallback"]
        fold = calibrated["fold"].astype(str) if per_fold else SPLIT_FOLD
        at = pd.MultiIndex.from_frame(calibrated[["method", "level", "step"]].assign(fold=fold))
        parts.append(calibrated.assign(fallback=flags.reindex(at).to_numpy(dtype=bool)))
    return pd.concat(parts, ignore_index=True)


# ---------------------------------------------------------------------------------- per group
def coverage_by_group(  # noqa: PLR0913 (the calibration's settings, by name)
    rows: pd.DataFrame,
    scheme: str,
    *,
    resamples: int,
    interval: float,
    seed: int,
    flag_min_instances: int,
    flag_shortfall: float,
) -> pd.DataFrame:
    """One row per group × method × level of calibrated ``rows`` (one step, with a ``group``
    column and, for Mondrian, ``fallback``): :data:`GROUP_COVERAGE_COLUMNS`. ``flagged``: at least
    ``flag_min_instances`` instances and coverage below level − ``flag_shortfall``."""
    rng = np.random.default_rng(seed)
    if "fallback" not in rows.columns:
        rows = rows.assign(fallback=False)
    out = []
    for (group, method, level), part in rows.groupby([GROUP, "method", "level"], sort=True):
        low, high = coverage_interval(part, resamples, interval, rng)
        out.append(
            {
                "scheme": scheme,
                GROUP: group,
                "method": method,
                "level": float(level),
                "step": int(part["step"].iloc[0]),
                "instances": len(part),
                "tracks": part["base_track"].nunique(),
                "coverage": float(part["covered"].mean()),
                "coverage_low": low,
                "coverage_high": high,
                "mean_area": float(part["calibrated_area"].mean()),
                "fallback": bool(part["fallback"].any()),
            }
        )
    table = pd.DataFrame(out, columns=list(GROUP_COVERAGE_COLUMNS[:-1]))
    table["flagged"] = flagged(table, flag_min_instances, flag_shortfall)
    return table


def flagged(table: pd.DataFrame, min_instances: int, shortfall: float) -> np.ndarray:
    """Rows with at least ``min_instances`` instances whose coverage is more than ``shortfall``
    under their level."""
    level = table["level"].to_numpy(dtype=float)
    coverage = table["coverage"].to_numpy(dtype=float)
    under = coverage < level - shortfall - RANK_SLACK  # exactly the shortfall is not more
    return (table["instances"].to_numpy() >= min_instances) & under


# ---------------------------------------------------------------------------------- the report
@dataclass(frozen=True)
class ContextCalibration:
    """What :func:`context_calibration` gives the reachability stage (datasets in brackets).

    Attributes:
        table: :data:`GROUP_COVERAGE_COLUMNS`, pooled and (with ``mondrian``) Mondrian rows
            (``calibration_by_context``).
        lambdas: Mondrian λ, :data:`MONDRIAN_LAMBDA_COLUMNS`, empty without ``mondrian``
            (``mondrian_calibration``).
        markdown: the join's counts, the table, the flagged groups and the groups that fell back
            (``calibration_by_context_markdown``).
        metrics: MLflow ``{key: {"value", "step"}}`` (``calibration_by_context_metrics``).
    """

    table: pd.DataFrame
    lambdas: pd.DataFrame
    markdown: str
    metrics: dict


def context_calibration(  # noqa: PLR0913 (the run's calibrated rows and settings, by name)
    calibrated_sets: pd.DataFrame,
    chunk_context: pd.DataFrame,
    settings: CalibrationSettings,
    *,
    per_fold: bool,
    calibration_sets: pd.DataFrame | None = None,
) -> ContextCalibration:
    """The run's calibration per context group at the final step, pooled and (with
    ``settings.mondrian``) Mondrian (:class:`ContextCalibration`).

    ``calibrated_sets``: the out-of-fold ``reachable_sets`` (``per_fold``, cross-conformal) or
    the test rows of the split; ``calibration_sets``: without CV, the validation rows λ comes
    from (None with CV: the out-of-fold gauges calibrate each other)."""
    columns = list(GROUP_COVERAGE_COLUMNS)
    empty = pd.DataFrame({c: pd.Series(dtype=object) for c in columns})
    no_lambdas = pd.DataFrame({c: pd.Series(dtype=object) for c in MONDRIAN_LAMBDA_COLUMNS})
    no_calibration_set = not per_fold and (calibration_sets is None or calibration_sets.empty)
    if calibrated_sets.empty or no_calibration_set:  # as calibration_report: not calibratable
        return ContextCalibration(
            empty, no_lambdas, "# Coverage per context group\n\nnothing calibrated\n", {}
        )
    gauges = gauge_table(calibrated_sets)
    calibration = None if calibration_sets is None else gauge_table(calibration_sets)
    step = int(gauges["step"].max())
    every_id = gauges["instance_id"]
    if calibration is not None:
        every_id = pd.concat([every_id, calibration["instance_id"]])
    groups, counts = instance_groups(every_id, chunk_context, settings.groups)
    options = {
        "resamples": settings.resamples,
        "interval": settings.interval,
        "seed": settings.seed,
        "flag_min_instances": settings.flag_min_instances,
        "flag_shortfall": settings.flag_shortfall,
    }
    _, pooled_rows = calibrate(
        gauges, settings.levels, calibration=calibration, target=settings.target
    )
    pooled_rows = pooled_rows[pooled_rows["step"] == step]
    pooled_rows = pooled_rows.assign(
        **{GROUP: groups.reindex(pooled_rows["instance_id"]).to_numpy()}
    )
    tables = [coverage_by_group(pooled_rows, POOLED, **options)]
    lambdas = no_lambdas
    if settings.mondrian is not None:
        cells, _ = instance_groups(every_id, chunk_context, settings.mondrian)
        lambdas = mondrian_lambdas(
            gauges, cells, settings.levels, calibration=calibration, target=settings.target
        )
        rows = apply_mondrian(gauges, cells, lambdas, per_fold=per_fold)
        rows = rows[rows["step"] == step].drop(columns=GROUP)
        rows = rows.assign(**{GROUP: groups.reindex(rows["instance_id"]).to_numpy()})
        tables.append(coverage_by_group(rows, MONDRIAN, **options))
    table = pd.concat(tables, ignore_index=True)[columns]
    markdown = context_markdown(table, lambdas, counts, settings)
    return ContextCalibration(table, lambdas, markdown, context_metrics(table))


def context_metrics(table: pd.DataFrame) -> dict:
    """``<scheme>.<method>.<group>.coverage_<level %>`` and ``….instances_<level %>``, the
    group's ``/`` as ``_`` (one name part, as the other calibration metrics)."""
    metrics = {}
    for r in table.to_dict("records"):
        group = str(r[GROUP]).replace(GROUP_SEPARATOR, "_")
        tag = f"{r['scheme']}.{r['method']}.{group}.{{}}_{100 * r['level']:g}"
        if math.isfinite(r["coverage"]):
            metrics[tag.format("coverage")] = {"value": float(r["coverage"]), "step": 0}
        metrics[tag.format("instances")] = {"value": float(r["instances"]), "step": 0}
    return metrics


def context_markdown(
    table: pd.DataFrame, lambdas: pd.DataFrame, counts: dict, settings: CalibrationSettings
) -> str:
    """The table as Markdown, with the join's counts, the flagged groups and the fallbacks."""
    grouping = " × ".join(settings.groups)
    lines = [
        f"# Coverage per context group ({grouping}; final step)",
        "",
        f"- {counts['instances']} calibrated and calibration instances, "
        f"{counts['without_context_row']} without a chunk_context row (`{UNKNOWN}`)",
    ]
    lines += [f"- {c}: {values}" for c, values in counts["values"].items()]
    if settings.mondrian is not None:
        fell = lambdas[lambdas["fallback"].astype(bool)]
        cells = sorted({(g, f"{100 * q:g} %") for g, q in zip(fell[GROUP], fell["level"])})
        lines.append(
            f"- Mondrian λ per {' × '.join(settings.mondrian)}; pooled λ where a group has too "
            f"few gauges: {', '.join(f'{g} at {q}' for g, q in cells) or 'none'}"
        )
    lines += ["", flag_lines(table, settings.flag_min_instances, settings.flag_shortfall), ""]
    lines += [
        "| scheme | group | method | level | n / tracks | coverage [90 % interval] | "
        "mean area (m²) |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['scheme']} | {r[GROUP]} | {r['method']} | {100 * r['level']:g} % | "
        f"{r['instances']} / {r['tracks']} | {100 * r['coverage']:.1f} "
        f"[{100 * r['coverage_low']:.1f}, {100 * r['coverage_high']:.1f}]"
        f"{' ⚑' if r['flagged'] else ''} | {r['mean_area']:.2f} |"
        for r in table.to_dict("records")
    ]
    return "\n".join(lines) + "\n"


def flag_lines(table: pd.DataFrame, min_instances: int, shortfall: float) -> str:
    """One line naming every flagged row of a :data:`GROUP_COVERAGE_COLUMNS` table, or saying
    there is none."""
    hit = table[table["flagged"].astype(bool)]
    rule = f"≥ {min_instances} instances, more than {100 * shortfall:g} points under the level"
    if hit.empty:
        return f"no context group flagged ({rule})"
    named = [
        f"{r['scheme']} {r['method']} {r[GROUP]} at {100 * r['level']:g} %: "
        f"{100 * r['coverage']:.1f} % of {r['instances']}"
        for r in hit.to_dict("records")
    ]
    return f"flagged context groups ({rule}): " + "; ".join(named)
