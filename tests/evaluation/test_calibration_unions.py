"""Calibration of union rows (``selection.unions``): the calibrated area is the exact area of the
union of the parts each scaled by λ about its own centre, against shapely directly; the summary's
bootstrap areas and ratio to the box on union rows, against plain rows of the same areas."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import shapely
from test_evaluation_calibration import hand_table

from ped_pipeline.evaluation.bootstrap import _resampled_calibration, calibration_summary
from ped_pipeline.evaluation.calibration import PARTS, calibrate, gauge_table
from ped_pipeline.selection.unions import UNION_PARTS


def square(cx: float, cy: float, half: float) -> list[float]:
    """A stored part: the square of half side ``half`` about (cx, cy) (directions (h, 0), (0, h))."""
    return [cx, cy, half, 0.0, 0.0, half]


def scaled_box(part: list[float], lam: float) -> shapely.Polygon:
    cx, cy, h = part[0], part[1], part[2]
    return shapely.box(cx - lam * h, cy - lam * h, cx + lam * h, cy + lam * h)


def with_parts(table: pd.DataFrame, parts_of) -> pd.DataFrame:
    """Method ``a``'s rows of ``table`` with the parts ``parts_of(area)`` (None: plain rows)."""
    a = (table["method"] == "a").to_numpy()
    parts = [parts_of(area) if union else None for area, union in zip(table["area"], a)]
    return table.assign(**{PARTS: parts})


def test_the_gauge_table_carries_each_union_rows_parts_per_step():
    steps = [[square(0, 0, 1), square(1, 0, 1)], [square(0, 0, 2), square(1, 0, 2)]]
    rs = pd.DataFrame(
        {
            "instance_id": ["C/r/P1#0", "C/r/P1#0"],
            "track_id": ["C/r/P1", "C/r/P1"],
            "fold": [0, 0],
            "method": ["raw_clusters", "physics"],
            "gauge_per_step": [[0.5, 2.0], [0.1, 0.2]],
            "area_per_step": [[6.0, 24.0], [4.0, 5.0]],
            UNION_PARTS: [steps, None],
        }
    )
    table = gauge_table(rs)
    assert table[PARTS].tolist() == [steps[0], steps[1], None, None]
    with pytest.raises(ValueError, match="union_parts: 1 steps"):
        gauge_table(rs.assign(**{UNION_PARTS: [steps[:1], None]}))


def test_a_calibrated_union_area_is_shapelys_area_of_the_scaled_parts():
    # method a: two squares of half side h overlapping by half (area 4h² + 4h² − 2h²) = the table's
    table = with_parts(
        hand_table(), lambda area: [square(0, 0, np.sqrt(area / 6)), square(np.sqrt(area / 6), 0,
                                                                          np.sqrt(area / 6))]
    )  # fmt: skip
    _, rows = calibrate(table, [0.5])
    union = rows[rows["method"] == "a"]
    for _, row in union.iterrows():
        lam = row["lambda"]
        direct = shapely.union_all([scaled_box(p, lam) for p in row[PARTS]]).area
        assert row["calibrated_area"] == pytest.approx(direct, rel=1e-12)
        assert row["calibrated_area"] != pytest.approx(lam**2 * row["area"])  # overlaps change
    plain = rows[rows["method"] == "physics"]  # the plain rows: λ² · area as ever
    np.testing.assert_allclose(
        plain["calibrated_area"], plain["lambda"] ** 2 * plain["area"], rtol=1e-15
    )


@pytest.mark.parametrize(
    "parts_of",
    [
        # two copies of one square: the union is the square (area λ² · a at every λ)
        lambda a: [square(0, 0, np.sqrt(a) / 2), square(0, 0, np.sqrt(a) / 2)],
        # two squares of area a/2 far apart: the union is their sum at every λ calibrated here
        lambda a: [square(0, 0, np.sqrt(a / 2) / 2), square(1e4, 0, np.sqrt(a / 2) / 2)],
    ],
    ids=["same square twice", "far apart"],
)
def test_the_summary_of_union_rows_equals_plain_rows_of_the_same_areas(parts_of):
    plain = calibration_summary(hand_table(), [0.5, 0.9], resamples=40)
    union = calibration_summary(with_parts(hand_table(), parts_of), [0.5, 0.9], resamples=40)
    for column in ("mean_area", "mean_area_low", "mean_area_high", "median_area",
                   "area_ratio_to_physics", "area_ratio_low", "area_ratio_high"):  # fmt: skip
        np.testing.assert_allclose(union[column], plain[column], rtol=1e-9)
    assert union["coverage"].tolist() == plain["coverage"].tolist()


def test_resampled_union_areas_with_unit_weights_are_the_calibrated_areas():
    table = with_parts(hand_table(), lambda a: [square(0, 0, 1.0), square(0.7, 0.4, 0.8)])
    a = table[(table["method"] == "a") & (table["step"] == 1)].assign(
        base_track=lambda t: t["track_id"].str.replace(r"~\d+$", "", regex=True)
    )
    tracks = pd.Index(sorted(a["base_track"].unique()))
    ones = (tracks, np.ones((1, len(tracks))))
    parts = [(a[a["fold"] != f], ones, a[a["fold"] == f], ones) for f in range(3)]
    _, _, area = _resampled_calibration(parts, [0.5, 0.9])
    # λ = 0.7 (folds 0, 1) and 0.6 (fold 2), as in the plain test; at 0.9 λ = ∞
    at = {0.7: 6, 0.6: 3}
    expected = sum(
        n * shapely.union_all([scaled_box(square(0, 0, 1.0), lam), shapely.box(
            0.7 - 0.8 * lam, 0.4 - 0.8 * lam, 0.7 + 0.8 * lam, 0.4 + 0.8 * lam)]).area
        for lam, n in at.items()
    )  # fmt: skip
    assert area[0, 0] == pytest.approx(expected, rel=1e-12) and area[1, 0] == np.inf


def test_resampled_areas_of_a_method_with_union_and_single_set_rows():
    # fold 0's first instance fell back (one zonotope, area 2.0): λ²·area; the others are unions
    table = with_parts(hand_table(), lambda a: [square(0, 0, 1.0), square(0.7, 0.4, 0.8)])
    a = table[(table["method"] == "a") & (table["step"] == 1)].assign(
        base_track=lambda t: t["track_id"].str.replace(r"~\d+$", "", regex=True)
    )
    single = a["instance_id"] == a["instance_id"].iloc[0]
    a[PARTS] = [None if s else p for s, p in zip(single, a[PARTS], strict=True)]
    tracks = pd.Index(sorted(a["base_track"].unique()))
    ones = (tracks, np.ones((1, len(tracks))))
    parts = [(a[a["fold"] != f], ones, a[a["fold"] == f], ones) for f in range(3)]
    _, _, area = _resampled_calibration(parts, [0.5])

    def union_area(lam):
        return shapely.union_all(
            [scaled_box(square(0, 0, 1.0), lam), scaled_box(square(0.7, 0.4, 0.8), lam)]
        ).area

    # fold 0 (λ 0.7): one single set and two unions; fold 1 (0.7): three unions; fold 2 (0.6)
    expected = 0.7**2 * 2.0 + 5 * union_area(0.7) + 3 * union_area(0.6)
    assert area[0, 0] == pytest.approx(expected, rel=1e-12)
    _, rows = calibrate(a.drop(columns="base_track"), [0.5])
    assert rows["calibrated_area"].sum() == pytest.approx(expected, rel=1e-12)
