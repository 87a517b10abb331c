"""Conformal calibration on hand-made gauge tables whose order statistics are worked out here."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from ped_pipeline.evaluation.bootstrap import (
    SUMMARY_COLUMNS,
    _resampled_calibration,
    calibration_summary,
)
from ped_pipeline.evaluation.calibration import (
    apply_calibration,
    calibrate,
    conformal_lambda,
    conformal_rank,
    cross_conformal,
    gauge_table,
    split_conformal,
)
from ped_pipeline.evaluation.calibration_report import (
    coverage_area_figure,
    reference_curve,
    summary_markdown,
)

# Three folds by track, three instances each; the parts P1~1 and P6~2 share their base's fold.
TRACKS = [["P1", "P1~1", "P2"], ["P3", "P3", "P4"], ["P5", "P6", "P6~2"]]
GAUGES = [[0.1, 0.5, 0.9], [0.2, 0.6, 1.0], [0.3, 0.7, 1.1]]


def hand_table(scale_physics: float = 2.0) -> pd.DataFrame:
    """Method ``a`` with GAUGES at step 1 (area 2.0 each) and GAUGES + 1 at step 2 (area 8.0);
    ``physics`` the same instances with gauges × ``scale_physics``."""
    rows = []
    for fold, (tracks, gauges) in enumerate(zip(TRACKS, GAUGES, strict=True)):
        for i, (track, g) in enumerate(zip(tracks, gauges, strict=True)):
            for method, factor in (("a", 1.0), ("physics", scale_physics)):
                for step, shift, area in ((1, 0.0, 2.0), (2, 1.0, 8.0)):
                    rows.append(
                        {
                            "instance_id": f"C/r/{track}#{i}",
                            "track_id": f"C/r/{track}",
                            "fold": fold,
                            "method": method,
                            "step": step,
                            "gauge": factor * (g + shift),
                            "area": area,
                        }
                    )
    return pd.DataFrame(rows)


def lam(lambdas: pd.DataFrame, method: str, level: float, step: int, fold: str) -> float:
    row = lambdas[
        (lambdas["method"] == method)
        & (lambdas["level"] == level)
        & (lambdas["step"] == step)
        & (lambdas["fold"] == fold)
    ]
    assert len(row) == 1
    return float(row["lambda"].iloc[0])


def test_conformal_rank_and_lambda_by_hand():
    assert conformal_rank(6, 0.5) == 4  # ⌈7·0.5⌉ = ⌈3.5⌉
    assert conformal_rank(9, 0.8) == 8  # ⌈10·0.8⌉ = 8 exactly
    assert conformal_rank(99, 0.07) == 7  # 100·0.07 is 7.000000000000001 in floating point
    assert conformal_rank(6, 0.9) == 7  # ⌈6.3⌉ > 6: not calibratable
    g = np.array([[0.3, 5.0], [0.1, 4.0], [0.2, 6.0], [0.4, 3.0]])
    np.testing.assert_array_equal(conformal_lambda(g, 0.5), [0.3, 5.0])  # 3rd smallest of 4
    np.testing.assert_array_equal(conformal_lambda(g, 0.8), [0.4, 6.0])  # ⌈5·0.8⌉ = 4: the max
    np.testing.assert_array_equal(conformal_lambda(np.zeros((0, 2)), 0.5), [np.inf, np.inf])
    with pytest.raises(ValueError, match="level"):
        conformal_rank(10, 1.0)


def test_conformal_lambda_at_the_largest_rank():
    g = np.array([0.3, 0.1, 0.2, 0.4])
    assert conformal_lambda(g, 0.79) == 0.4  # ⌈5·0.79⌉ = 4 = n: the largest gauge
    assert conformal_lambda(g, 0.81) == np.inf  # ⌈4.05⌉ = 5 > n


def test_cross_conformal_by_hand():
    lambdas = cross_conformal(hand_table(), [0.5, 0.8, 0.9])
    # Fold 0 is calibrated on folds 1, 2: {0.2, 0.3, 0.6, 0.7, 1.0, 1.1}, n = 6.
    assert lam(lambdas, "a", 0.5, 1, "0") == 0.7  # rank ⌈7·0.5⌉ = 4
    assert lam(lambdas, "a", 0.5, 1, "1") == 0.7  # {0.1, 0.3, 0.5, 0.7, 0.9, 1.1}
    assert lam(lambdas, "a", 0.5, 1, "2") == 0.6  # {0.1, 0.2, 0.5, 0.6, 0.9, 1.0}
    assert lam(lambdas, "a", 0.5, 1, "all") == 0.6  # rank ⌈10·0.5⌉ = 5 of all nine
    assert lam(lambdas, "a", 0.8, 1, "0") == 1.1  # rank ⌈5.6⌉ = 6: the largest
    assert lam(lambdas, "a", 0.8, 1, "2") == 1.0
    assert lam(lambdas, "a", 0.8, 1, "all") == 1.0  # rank 8 of nine
    assert lam(lambdas, "a", 0.9, 1, "0") == np.inf  # rank 7 > 6: not calibratable
    assert lam(lambdas, "a", 0.9, 1, "all") == 1.1  # rank 9 of nine
    assert lam(lambdas, "a", 0.5, 2, "0") == pytest.approx(1.7)  # step 2: gauges + 1
    assert lam(lambdas, "physics", 0.5, 1, "2") == pytest.approx(1.2)
    row = lambdas[(lambdas["fold"] == "0") & (lambdas["level"] == 0.5)].iloc[0]
    assert (row["n"], row["rank"]) == (6, 4)
    assert len(lambdas) == 2 * 3 * 2 * 4  # methods × levels × steps × (3 folds + all)


def test_calibrated_coverage_and_area_by_hand():
    lambdas, rows = calibrate(hand_table(), [0.5])
    a = rows[(rows["method"] == "a") & (rows["step"] == 1)]
    # λ = 0.7, 0.7, 0.6 for folds 0, 1, 2: covered 2 + 2 + 1 of the nine.
    assert int(a["covered"].sum()) == 5
    np.testing.assert_allclose(
        np.sort(a["calibrated_area"].to_numpy()), [0.72] * 3 + [0.98] * 6
    )  # 2·λ²
    summary = calibration_summary(hand_table(), [0.5])
    assert list(summary.columns) == list(SUMMARY_COLUMNS)
    s = summary[(summary["method"] == "a") & (summary["step"] == 1)].iloc[0]
    assert (s["n"], s["tracks"], bool(s["calibratable"])) == (9, 6, True)  # 6 base tracks
    assert s["coverage"] == pytest.approx(5 / 9)
    assert s["mean_area"] == pytest.approx((6 * 0.98 + 3 * 0.72) / 9)
    assert s["median_area"] == pytest.approx(0.98)
    # physics: gauges × 2 → λ × 2 → areas × 4, the same instances covered.
    p = summary[(summary["method"] == "physics") & (summary["step"] == 1)].iloc[0]
    assert p["coverage"] == pytest.approx(5 / 9)
    assert s["area_ratio_to_physics"] == pytest.approx(0.25)
    assert s["area_ratio_low"] == pytest.approx(0.25) and s["area_ratio_high"] == pytest.approx(
        0.25
    )  # paired resamples: the ratio is 1/4 on every resample
    assert p["area_ratio_to_physics"] == pytest.approx(1.0)
    for point in ("coverage", "mean_area"):
        low, high = f"{point}_low", f"{point}_high"
        assert (summary[low] <= summary[point] + 1e-12).all()
        assert (summary[point] <= summary[high] + 1e-12).all()
    assert "55.6 %" in summary_markdown(summary)


def test_not_calibratable_levels_are_reported():
    summary = calibration_summary(hand_table(), [0.9])
    s = summary[(summary["method"] == "a") & (summary["step"] == 1)].iloc[0]
    assert not s["calibratable"] and s["coverage"] == 1.0  # λ = ∞: the whole plane
    assert s["mean_area"] == np.inf and s["mean_area_high"] == np.inf
    assert "not calibratable" in summary_markdown(summary)


def test_a_fold_is_never_calibrated_on_its_own_gauges():
    rng = np.random.default_rng(3)
    n, steps, folds = 60, 5, 5
    base = pd.DataFrame(
        {
            "instance_id": np.repeat([f"X/r/P{i}#0" for i in range(n)], steps),
            "track_id": np.repeat([f"X/r/P{i}" for i in range(n)], steps),
            "fold": np.repeat(np.arange(n) % folds, steps),
            "method": "m",
            "step": np.tile(np.arange(1, steps + 1), n),
            "gauge": rng.exponential(size=n * steps),
            "area": 1.0,
        }
    )
    levels = [0.5, 0.9]
    before = cross_conformal(base, levels)
    for f in range(folds):
        scaled = base.copy()
        own = scaled["fold"] == f
        scaled.loc[own, "gauge"] *= 10.0
        after = cross_conformal(scaled, levels)
        same = before["fold"] == str(f)
        np.testing.assert_array_equal(after.loc[same, "lambda"], before.loc[same, "lambda"])
        # The other folds (and fold all) do use fold f's gauges.
        assert not np.array_equal(after.loc[~same, "lambda"], before.loc[~same, "lambda"])


def test_split_conformal_from_a_separate_calibration_set():
    table = hand_table()
    calibration = table[table["fold"] != 0]  # six instances
    test = table[table["fold"] == 0]
    lambdas = split_conformal(calibration, [0.5])
    assert set(lambdas["fold"]) == {"validation"}
    assert (
        lam(lambdas, "a", 0.5, 1, "validation") == 0.7
    )  # rank 4 of {0.2, 0.3, 0.6, 0.7, 1.0, 1.1}
    rows = apply_calibration(test, lambdas, per_fold=False)
    a = rows[(rows["method"] == "a") & (rows["step"] == 1)]
    assert a["covered"].tolist() == [True, True, False]  # 0.1, 0.5 ≤ 0.7 < 0.9
    _, same = calibrate(test, [0.5], calibration=calibration)
    pd.testing.assert_frame_equal(same, rows)
    with pytest.raises(ValueError, match="no λ"):
        apply_calibration(test, lambdas, per_fold=True)  # fold "0" was not calibrated


def _independent_table(tracks_per_fold: int, rng: np.random.Generator) -> pd.DataFrame:
    """200 instances in 5 folds; each track's instances are all covered-ish or all not (the
    gauges of a track are equal), so resampling tracks sees fewer independent units."""
    n, folds = 200, 5
    fold = np.arange(n) % folds
    track = [f"X/r/F{f}T{(i // folds) % tracks_per_fold}" for i, f in enumerate(fold)]
    by_track = {t: rng.exponential() for t in set(track)}
    return pd.DataFrame(
        {
            "instance_id": [f"X/r/I{i}#0" for i in range(n)],
            "track_id": track,
            "fold": fold,
            "method": "m",
            "step": 1,
            "gauge": [by_track[t] for t in track],
            "area": 1.0,
        }
    )


def test_resampling_is_by_track():
    rng = np.random.default_rng(5)
    many = calibration_summary(_independent_table(40, rng), [0.8]).iloc[0]  # 200 tracks
    few = calibration_summary(_independent_table(2, rng), [0.8]).iloc[0]  # 10 tracks
    assert (many["tracks"], few["tracks"]) == (200, 10)
    width = {k: s["coverage_high"] - s["coverage_low"] for k, s in (("many", many), ("few", few))}
    assert width["few"] > 2 * width["many"]  # ten independent units, not 200
    table = hand_table()
    s = calibration_summary(table, [0.5])
    a = s[(s["method"] == "a") & (s["step"] == 1)].iloc[0]
    assert a["coverage_low"] <= a["coverage"] <= a["coverage_high"]
    assert a["mean_area_low"] < a["mean_area_high"]  # λ is re-calibrated on each resample
    pd.testing.assert_frame_equal(s, calibration_summary(table, [0.5]))  # seeded
    assert not calibration_summary(table, [0.5], seed=1).equals(s)
    only_last = calibration_summary(table, [0.5], interval_steps=[2])
    assert only_last.loc[only_last["step"] == 1, "coverage_low"].isna().all()
    assert only_last.loc[only_last["step"] == 2, "coverage_low"].notna().all()


def test_resampled_calibration_with_unit_weights_is_the_calibration():
    table = hand_table()
    a = table[(table["method"] == "a") & (table["step"] == 1)].assign(
        base_track=lambda t: t["track_id"].str.replace(r"~\d+$", "", regex=True)
    )
    tracks = pd.Index(sorted(a["base_track"].unique()))
    ones = (tracks, np.ones((1, len(tracks))))
    parts = [(a[a["fold"] != f], ones, a[a["fold"] == f], ones) for f in range(3)]
    covered, count, area = _resampled_calibration(parts, [0.5, 0.9])
    assert count.tolist() == [9.0]
    assert covered[:, 0].tolist() == [5.0, 9.0]  # λ = 0.7, 0.7, 0.6; at 0.9 λ = ∞
    assert area[0, 0] == pytest.approx(6 * 0.98 + 3 * 0.72) and area[1, 0] == np.inf


def test_split_conformal_summary_resamples_both_sets():
    table = hand_table()
    calibration = table[table["fold"] != 0]
    test = table[table["fold"] == 0]
    s = calibration_summary(test, [0.5], calibration=calibration)
    a = s[(s["method"] == "a") & (s["step"] == 1)].iloc[0]
    assert a["coverage"] == pytest.approx(2 / 3)  # λ = 0.7 on {0.1, 0.5, 0.9}
    assert a["mean_area"] == pytest.approx(0.98)
    assert a["coverage_low"] < a["coverage_high"]


def test_gauge_table_from_reachable_sets_rows():
    rs = pd.DataFrame(
        {
            "instance_id": ["C/r/P1~1#0", "C/r/P1~1#0"],
            "track_id": ["C/r/P1~1", "C/r/P1~1"],
            "fold": [3, 3],
            "method": ["baseline", "physics"],
            "gauge_per_step": [[0.5, 2.0], [0.1, 0.2]],
            "area_per_step": [[1.0, 3.0], [4.0, 5.0]],
        }
    )
    table = gauge_table(rs)
    assert table["base_track"].unique().tolist() == ["C/r/P1"]
    assert table["step"].tolist() == [1, 2, 1, 2]
    assert table["gauge"].tolist() == [0.5, 2.0, 0.1, 0.2]
    assert table["area"].tolist() == [1.0, 3.0, 4.0, 5.0]
    bad = rs.assign(gauge_per_step=[[0.5, np.nan], [0.1, 0.2]])
    with pytest.raises(ValueError, match="NaN"):
        gauge_table(bad)
    two_folds = pd.concat([rs, rs.assign(instance_id="C/r/P1#1", track_id="C/r/P1", fold=0)])
    with pytest.raises(ValueError, match="several folds"):
        gauge_table(two_folds)


def test_coverage_area_figure():
    table = hand_table()
    summary = calibration_summary(table, [0.5, 0.8])
    curve = reference_curve(table, 1, levels=[0.3, 0.5, 0.7, 0.8, 0.9])
    assert curve["level"].tolist() == [0.3, 0.5, 0.7, 0.8, 0.9]
    assert curve["mean_area"].iloc[-1] == np.inf  # 0.9: not calibratable on six gauges
    fig = coverage_area_figure(summary, curve, 1)
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    assert len(ax.get_legend().get_texts()) == 3  # the physics curve, then a and physics
