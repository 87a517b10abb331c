"""Table I of the paper, by a stated rule, from the ``reachable_sets`` results, led by the same
methods at equal coverage (each calibrated to one level, its mean area beside the calibrated
box's: the only comparison of areas that means something, docs/calibration.md).

Rule: for each intersection and each oracle label cross_illegal /
cross_now / not_cross, the scenario instance is the one whose final area of the reference method
(the baseline) is the median among that label's instances there: the instance nearest to the
median value, ties by chunk_id (so with an even count the lower chunk_id of the two middle
instances, unless one of them is nearer). Every method's final area of that instance is reported
with its inclusion and status. Then, per intersection and over all instances, the average rows:
mean and median final area over **all** instances, and beside them the paper's conditioned mean
(only instances whose final set contains the truth and is < 1000 m²; each method then averages a
different subset, its size is given).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd

from ped_pipeline.selection.settings import method_label

TABLE_I_LABELS = ("cross_illegal", "cross_now", "not_cross")
REFERENCE_METHOD = "baseline"
OUTLIER_AREA = 1000.0  # m², the paper's cap of its conditioned average
ALL = "all"
ROW_MEAN = "mean (all instances)"
ROW_MEDIAN = "median (all instances)"
ROW_CONDITIONED = "conditioned mean (paper: inside and < 1000 m²)"

# The paper's Table I (m², final set, full SinD Tianjin; docs/method.md §6). None: not reported.
PAPER_TABLE_I: dict[str, dict[str, float | None]] = {
    "cross_illegal": {
        "baseline": 657.0511,
        "labeling": 122.0815,
        "raw_clusters": 204.1029,
        "transformer_clusters": 73.8813,
    },
    "cross_now": {
        "baseline": 454.6648,
        "labeling": 98.4315,
        "raw_clusters": None,  # "–" in the paper; its code printed 155.74
        "transformer_clusters": 172.4226,
    },
    "not_cross": {
        "baseline": 396.1144,
        "labeling": 141.6194,
        "raw_clusters": 169.2804,
        "transformer_clusters": 52.6826,
    },
    "average": {
        "baseline": 309.2136,
        "labeling": 175.6101,
        "raw_clusters": 320.1112,
        "transformer_clusters": 259.526,
    },
}
# State-inclusion accuracy at ~4.8 s read from the paper's figure (docs/method.md §6).
PAPER_INCLUSION: dict[str, float] = {
    "baseline": 0.98,
    "transformer_clusters": 0.94,
    "labeling": 0.90,
    "raw_clusters": 0.86,
}
PAPER_SCENARIO_CHUNKS = {  # the paper's three Table I scenarios (Tianjin 8_02_1)
    "cross_illegal": "P18#4",
    "cross_now": "P24#3",
    "not_cross": "P33#26",
}


def median_instance(candidates: pd.DataFrame, area: str = "final_area") -> pd.Series:
    """The row of ``candidates`` (chunk_id, ``area``) nearest to the median of ``area``; ties
    (equal distance) go to the smallest chunk_id."""
    if candidates.empty:
        raise ValueError("median_instance: no candidates")
    values = candidates[area].to_numpy(dtype=np.float64)
    gap = np.abs(values - np.median(values))
    order = np.lexsort((candidates["chunk_id"].astype(str).to_numpy(), gap))
    return candidates.iloc[order[0]]


def pick_instances(
    results: pd.DataFrame,
    labels: Sequence[str] = TABLE_I_LABELS,
    reference: str = REFERENCE_METHOD,
) -> pd.DataFrame:
    """One instance per (intersection, label) by the Table I rule.

    Returns columns intersection, label, instance_id, chunk_id, reference_area, label_median,
    n_label (instances of that label there); a label without instances gets a row with
    instance_id None and n_label 0.
    """
    ref = results[results["method"] == reference]
    if ref.empty:
        raise ValueError(f"Table I needs the reference method {reference!r} in the results")
    rows = []
    for intersection in sorted(ref["intersection"].unique()):
        here = ref[ref["intersection"] == intersection]
        for label in labels:
            pool = here[here["label"] == label]
            if pool.empty:
                rows.append(
                    {
                        "intersection": intersection,
                        "label": label,
                        "instance_id": None,
                        "chunk_id": None,
                        "reference_area": math.nan,
                        "label_median": math.nan,
                        "n_label": 0,
                    }
                )
                continue
            chosen = median_instance(pool)
            rows.append(
                {
                    "intersection": intersection,
                    "label": label,
                    "instance_id": chosen["instance_id"],
                    "chunk_id": chosen["chunk_id"],
                    "reference_area": float(chosen["final_area"]),
                    "label_median": float(pool["final_area"].median()),
                    "n_label": int(len(pool)),
                }
            )
    return pd.DataFrame(rows)


def conditioned_mean(rows: pd.DataFrame, outlier_area: float = OUTLIER_AREA) -> tuple[float, int]:
    """The paper's average: mean final area over the instances whose final set contains the
    truth and is < ``outlier_area``; and how many instances that is."""
    keep = rows["included_final"].astype(bool) & (rows["final_area"] < outlier_area)
    n = int(keep.sum())
    return (float(rows.loc[keep, "final_area"].mean()) if n else math.nan), n


def table_i(
    results: pd.DataFrame,
    methods: Iterable[str] | None = None,
    labels: Sequence[str] = TABLE_I_LABELS,
    reference: str = REFERENCE_METHOD,
    outlier_area: float = OUTLIER_AREA,
) -> pd.DataFrame:
    """Table I as a wide frame: one row per (group, row); per method ``<m>`` (final area, m²),
    ``<m>_included``, ``<m>_status`` for scenario rows and ``<m>_n`` (instances averaged) for
    the average rows. ``group`` = intersection or ``all``; ``kind`` = scenario | mean | median |
    conditioned_mean. With one intersection its average rows are the ``all`` rows, given once."""
    methods = list(methods or dict.fromkeys(results["method"]))
    picked = pick_instances(results, labels, reference)
    by_key = results.set_index(["instance_id", "method"])
    rows: list[dict] = []
    intersections = sorted(results["intersection"].unique())
    for group in [*intersections, ALL]:
        if group != ALL:
            for pick in picked[picked["intersection"] == group].to_dict("records"):
                if _missing(pick["instance_id"]):  # pandas 3 keeps a missing string as NaN
                    pick["instance_id"] = pick["chunk_id"] = None
                row = {
                    "group": group,
                    "row": pick["label"],
                    "kind": "scenario",
                    "instance_id": pick["instance_id"],
                    "chunk_id": pick["chunk_id"],
                    "n": pick["n_label"],
                    "reference_median": pick["label_median"],
                }
                for m in methods:
                    key = (pick["instance_id"], m)
                    if pick["instance_id"] is None or key not in by_key.index:
                        row.update({m: math.nan, f"{m}_included": None, f"{m}_status": None})
                        continue
                    r = by_key.loc[key]
                    row.update(
                        {
                            m: float(r["final_area"]),
                            f"{m}_included": bool(r["included_final"]),
                            f"{m}_status": str(r["status"]),
                        }
                    )
                rows.append(row)
        if group != ALL and len(intersections) == 1:
            continue  # its average rows are those of all instances, given once under ALL
        here = results if group == ALL else results[results["intersection"] == group]
        for kind, name in (
            ("mean", ROW_MEAN),
            ("median", ROW_MEDIAN),
            ("conditioned_mean", ROW_CONDITIONED),
        ):
            row = {
                "group": group,
                "row": name,
                "kind": kind,
                "instance_id": None,
                "chunk_id": None,
                "n": int(here["instance_id"].nunique()),
                "reference_median": math.nan,
            }
            for m in methods:
                r = here[here["method"] == m]
                if kind == "mean":
                    value, n = float(r["final_area"].mean()) if len(r) else math.nan, len(r)
                elif kind == "median":
                    value, n = float(r["final_area"].median()) if len(r) else math.nan, len(r)
                else:
                    value, n = conditioned_mean(r, outlier_area)
                row.update({m: value, f"{m}_n": int(n)})
            rows.append(row)
    return pd.DataFrame(rows)


def _missing(value) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _cell(row: dict, m: str) -> str:
    value = row.get(m)
    if _missing(value):
        return "–"
    text = f"{value:.2f}"
    if row["kind"] == "scenario":
        status = "" if _missing(row.get(f"{m}_status")) else str(row[f"{m}_status"])
        included = row.get(f"{m}_included")
        mark = "✓" if not _missing(included) and bool(included) else "✗"
        text += f" {mark}" + ("" if status == "ok" else f" ({status.split(':')[0]})")
    elif row["kind"] == "conditioned_mean":
        text += f" (n={int(row.get(f'{m}_n'))})"
    return text


BOX = "physics"  # the calibrated box every equal-coverage area is divided by


def equal_coverage_lead(equal_coverage: pd.DataFrame | None) -> list[str]:
    """The lead of Table I: per method, over all instances, the coverage and mean area at equal
    coverage (``table_i_calibrated``: scope, method, level, n, coverage, mean_area, median_area)
    and the ratio to the calibrated box's mean area (the same v₀ for every method and the box);
    nothing without such a table."""
    if equal_coverage is None or equal_coverage.empty:
        return []
    rows = equal_coverage[equal_coverage["scope"].astype(str) == ALL]
    if rows.empty:
        return []
    box = rows.loc[rows["method"] == BOX, "mean_area"]
    box_area = float(box.iloc[0]) if len(box) else math.nan
    level = 100 * float(rows["level"].iloc[0])
    lines = [
        f"# Table I at equal coverage ({level:g} %, final sets at 4.8 s)",
        "",
        "Every method's sets scaled by its calibrated λ to the same coverage (docs/calibration.md),"
        " its mean area beside the calibrated box's (the physics bound, the same v₀ for every"
        " method and the box): below 1 is smaller than the box. The uncalibrated table follows.",
        "",
        "| method | n | coverage | mean area (m²) | ÷ the box |",
        "|---|---|---|---|---|",
    ]
    for r in rows.sort_values("mean_area", kind="stable").to_dict("records"):
        ratio = r["mean_area"] / box_area if math.isfinite(box_area) and box_area > 0 else math.nan
        shown = "–" if math.isnan(ratio) else f"{ratio:.2f}"
        lines.append(
            f"| {method_label(r['method'])} | {int(r['n'])} | {100 * r['coverage']:.1f} % | "
            f"{r['mean_area']:.2f} | {shown} |"
        )
    return [*lines, ""]


def table_i_markdown(
    table: pd.DataFrame, methods: Sequence[str], equal_coverage: pd.DataFrame | None = None
) -> str:
    """Table I as Markdown (areas in m²; methods by their display labels), led by the methods at
    equal coverage (:func:`equal_coverage_lead`, when ``equal_coverage`` is given), with the
    paper's Table I beside it."""
    head = ["intersection", "row", "instance", *[method_label(m) for m in methods]]
    lines = [
        *equal_coverage_lead(equal_coverage),
        "# Table I: final-set area (m²) at 4.8 s, uncalibrated",
        "",
        "Scenario rows: the instance whose baseline final area is the median of its label's "
        "instances at that intersection (ties by chunk_id); ✓/✗ = truth inside the final set; "
        "a status in brackets = the method fell back. Average rows: over all instances; the "
        "conditioned mean is the paper's (only instances whose final set contains the truth and "
        "is < 1000 m², n per method).",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for row in table.to_dict("records"):
        if row["kind"] != "scenario":
            instance = f"{int(row['n'])} instances"
        elif _missing(row["chunk_id"]):
            instance = "no instance"
        else:
            instance = f"{row['chunk_id']} (median of {int(row['n'])})"
        cells = [row["group"], row["row"], instance, *[_cell(row, m) for m in methods]]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    paper_methods = [m for m in methods if m in PAPER_TABLE_I["average"]]
    lines += [
        "",
        "Paper (full SinD Tianjin, its test recording; conditioned average):",
        "",
        "| row | " + " | ".join(method_label(m) for m in paper_methods) + " |",
        "|---|" + "---|" * len(paper_methods),
    ]
    for row, values in PAPER_TABLE_I.items():
        cells = ["–" if values[m] is None else f"{values[m]:.2f}" for m in paper_methods]
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
