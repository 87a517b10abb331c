"""Coverage of the whole path: the share inside at every step under per-step λ, and one λ for the
whole path (``calibration.target: whole_path``), on gauge tables whose answers are worked out here."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ped_pipeline.evaluation.bootstrap import _resampled_path_coverage, calibration_summary
from ped_pipeline.evaluation.calibration import (
    CalibrationSettings,
    calibrate,
    checked_gauges,
    cross_conformal,
    path_coverage,
    split_conformal,
)
from ped_pipeline.evaluation.calibration_report import calibration_report
from ped_pipeline.parameter_model import ParameterError


def two_step_table(gauges: dict[str, tuple[float, float]], folds: dict[str, int]) -> pd.DataFrame:
    """Method ``m``, one track per instance, step 1 of area 1 and step 2 of area 4."""
    return pd.DataFrame(
        [
            {
                "instance_id": f"C/r/{name}#0",
                "track_id": f"C/r/{name}",
                "fold": folds[name],
                "method": "m",
                "step": step,
                "gauge": g[step - 1],
                "area": float(step * step),
            }
            for name, g in gauges.items()
            for step in (1, 2)
        ]
    )


def at(table: pd.DataFrame, step: int, column: str) -> float:
    [value] = table.loc[table["step"] == step, column].tolist()
    return value


# Split conformal, level 0.6: n = 4 calibration instances, rank ⌈5·0.6⌉ = 3.
CALIBRATION = {"A": (0.1, 0.4), "B": (0.2, 0.3), "C": (0.3, 0.2), "D": (0.4, 0.1)}
TEST = {
    "T1": (0.25, 0.25),
    "T2": (0.35, 0.1),
    "T3": (0.1, 0.35),
    "T4": (0.3, 0.3),
    "T5": (0.45, 0.2),
}


def split_tables() -> tuple[pd.DataFrame, pd.DataFrame]:
    return (
        two_step_table(CALIBRATION, dict.fromkeys(CALIBRATION, 0)),
        two_step_table(TEST, dict.fromkeys(TEST, 0)),
    )


def test_whole_path_coverage_under_per_step_lambda_by_hand():
    calibration, test = split_tables()
    lambdas = split_conformal(calibration, [0.6])
    # λ_1 = 3rd smallest of {0.1, 0.2, 0.3, 0.4} = 0.3; λ_2 = 3rd of {0.4, 0.3, 0.2, 0.1} = 0.3.
    assert lambdas["lambda"].tolist() == [0.3, 0.3]
    summary = calibration_summary(test, [0.6], calibration=calibration, resamples=50)
    # Step 1: T1, T3, T4 inside (≤ 0.3); step 2: T1, T2, T4, T5; at both steps: T1 and T4 only.
    assert at(summary, 1, "coverage") == pytest.approx(3 / 5)
    assert at(summary, 2, "coverage") == pytest.approx(4 / 5)
    assert at(summary, 1, "path_coverage") == pytest.approx(3 / 5)  # the path so far: step 1
    assert at(summary, 2, "path_coverage") == pytest.approx(2 / 5)
    for step in (1, 2):
        low, point, high = (at(summary, step, f"path_coverage{s}") for s in ("_low", "", "_high"))
        assert low <= point <= high


def test_one_lambda_for_the_whole_path_by_hand():
    calibration, test = split_tables()
    lambdas = split_conformal(calibration, [0.6], target="whole_path")
    # Path gauges (the largest over the steps): A 0.4, B 0.3, C 0.3, D 0.4; 3rd smallest 0.4.
    assert lambdas["lambda"].tolist() == [0.4, 0.4]  # the one λ, in every step's row
    assert (lambdas["n"].tolist(), lambdas["rank"].tolist()) == ([4, 4], [3, 3])
    summary = calibration_summary(
        test, [0.6], calibration=calibration, resamples=50, target="whole_path"
    )
    # Step 1: all but T5 (0.45) inside 0.4; step 2: all five; the whole path: four.
    assert at(summary, 1, "coverage") == pytest.approx(4 / 5)
    assert at(summary, 2, "coverage") == pytest.approx(5 / 5)
    assert at(summary, 2, "path_coverage") == pytest.approx(4 / 5)
    assert at(summary, 1, "mean_area") == pytest.approx(0.4**2 * 1)
    assert at(summary, 2, "mean_area") == pytest.approx(0.4**2 * 4)


# Cross-conformal, level 0.5, three folds of two instances: each fold's λ from the other four
# instances, rank ⌈5·0.5⌉ = 3.
CROSS = {
    "a": (0.1, 0.5),
    "b": (0.6, 0.2),
    "c": (0.3, 0.3),
    "d": (0.2, 0.7),
    "e": (0.5, 0.1),
    "f": (0.4, 0.4),
}
CROSS_FOLDS = {"a": 0, "b": 0, "c": 1, "d": 1, "e": 2, "f": 2}


def lambdas_of(lambdas: pd.DataFrame) -> dict[tuple[str, int], float]:
    return {(r.fold, r.step): r["lambda"] for _, r in lambdas.iterrows()}


def test_cross_conformal_whole_path_by_hand():
    table = two_step_table(CROSS, CROSS_FOLDS)
    per_step = lambdas_of(cross_conformal(table, [0.5]))
    # Fold 0 from c, d, e, f: step 1 {0.2, 0.3, 0.4, 0.5} → 0.4, step 2 {0.1, 0.3, 0.4, 0.7} → 0.4;
    # fold 1 from a, b, e, f: 0.5 and 0.4; fold 2 from a, b, c, d: 0.3 and 0.5.
    assert [per_step[str(f), k] for f in range(3) for k in (1, 2)] == [0.4, 0.4, 0.5, 0.4, 0.3, 0.5]
    summary = calibration_summary(table, [0.5], resamples=50)
    # Step 1: a, c, d inside; step 2: b, c, e, f; both: c only.
    assert at(summary, 1, "coverage") == pytest.approx(3 / 6)
    assert at(summary, 2, "coverage") == pytest.approx(4 / 6)
    assert at(summary, 2, "path_coverage") == pytest.approx(1 / 6)

    path = lambdas_of(cross_conformal(table, [0.5], target="whole_path"))
    # Path gauges a 0.5, b 0.6, c 0.3, d 0.7, e 0.5, f 0.4. Fold 0 from {0.3, 0.7, 0.5, 0.4} →
    # 0.5; fold 1 from {0.5, 0.6, 0.5, 0.4} → 0.5; fold 2 from {0.5, 0.6, 0.3, 0.7} → 0.6;
    # fold all: rank ⌈7·0.5⌉ = 4 of {0.3, 0.4, 0.5, 0.5, 0.6, 0.7} → 0.5.
    assert [path[f, k] for f in ("0", "1", "2", "all") for k in (1, 2)] == [
        0.5,
        0.5,
        0.5,
        0.5,
        0.6,
        0.6,
        0.5,
        0.5,
    ]
    summary = calibration_summary(table, [0.5], resamples=50, target="whole_path")
    # Inside the whole path: a (0.5 ≤ 0.5), c (0.3 ≤ 0.5), e and f (≤ 0.6); b and d are not.
    assert at(summary, 2, "path_coverage") == pytest.approx(4 / 6)
    assert at(summary, 1, "coverage") == pytest.approx(5 / 6)  # b (0.6 > 0.5) is out
    assert at(summary, 2, "coverage") == pytest.approx(5 / 6)  # d (0.7 > 0.5) is out


def resampled_by_copying(table: pd.DataFrame, copies: dict[str, int]) -> pd.DataFrame:
    """``table`` with each track's instances repeated ``copies[track]`` times (new ids)."""
    parts = [
        rows.assign(
            instance_id=rows["instance_id"] + f"~copy{j}", track_id=rows["track_id"] + f"T{j}"
        )
        for track, rows in table.groupby("track_id")
        for j in range(copies[track])
    ]
    return pd.concat(parts, ignore_index=True)


@pytest.mark.parametrize("target", ["per_step", "whole_path"])
@pytest.mark.parametrize("cross", [True, False])
def test_resampled_path_coverage_is_the_calibration_of_the_resample(target, cross):
    """Each bootstrap resample's count equals calibrating the resample written out (instances
    repeated as often as their track was drawn), for both designs and both targets."""
    rng = np.random.default_rng(7)
    n, steps, levels = 30, 4, [0.5, 0.8]
    table = pd.DataFrame(
        {
            "instance_id": np.repeat([f"X/r/P{i}#0" for i in range(n)], steps),
            "track_id": np.repeat([f"X/r/P{i}" for i in range(n)], steps),
            "fold": np.repeat(np.arange(n) % 3, steps),
            "method": "m",
            "step": np.tile(np.arange(1, steps + 1), n),
            "gauge": rng.exponential(size=n * steps).round(1),  # ties included
            "area": 1.0,
        }
    )
    table = checked_gauges(table)
    cal, test = (table, table) if cross else (table[table["fold"] != 0], table[table["fold"] == 0])
    lambda_rows = (
        cal
        if target == "per_step"
        else cal.assign(gauge=cal.groupby("instance_id")["gauge"].transform("max"))
    )
    tracks = pd.Index(sorted(table["base_track"].unique()))
    counts = rng.multinomial(n, np.full(n, 1 / n), 3).astype(np.float64)
    weights = (tracks, counts)
    steps_at, covered, count = _resampled_path_coverage(
        lambda_rows, weights, test, weights, levels=levels, report_steps=[2, 4], cross=cross
    )
    assert steps_at == [2, 4]
    for b in range(len(counts)):
        copies = dict(zip(tracks, counts[b].astype(int), strict=True))
        resampled_test = resampled_by_copying(test, copies)
        resampled_cal = None if cross else resampled_by_copying(cal, copies)
        _, rows = calibrate(resampled_test, levels, calibration=resampled_cal, target=target)
        expected = path_coverage(rows)
        assert count[b] == resampled_test["instance_id"].nunique()
        for j, level in enumerate(levels):
            for i, step in enumerate(steps_at):
                share = expected.loc[
                    (expected["level"] == level) & (expected["step"] == step), "path_coverage"
                ]
                assert covered[j, b, i] == pytest.approx(float(share.iloc[0]) * count[b])


def reachable_sets(n: int = 60, steps: int = 12, seed: int = 11) -> pd.DataFrame:
    """``reachable_sets`` rows of two methods: gauges that wander over the steps, 5 folds."""
    rng = np.random.default_rng(seed)
    rows = []
    for method, scale in (("physics", 1.0), ("m", 0.5)):
        wander = np.abs(1 + np.cumsum(rng.normal(0, 0.15, (n, steps)), axis=1)) * scale
        for i in range(n):
            rows.append(
                {
                    "instance_id": f"X/r/P{i}#0",
                    "track_id": f"X/r/P{i}",
                    "intersection": "X",
                    "fold": i % 5,
                    "method": method,
                    "gauge_per_step": wander[i].tolist(),
                    "area_per_step": (np.arange(1, steps + 1) * scale).tolist(),
                }
            )
    return pd.DataFrame(rows)


def test_the_whole_path_option_through_the_calibration_report():
    sets = reachable_sets()
    steps = {"0.6s": 6, "1.2s": 12}
    report = {
        target: calibration_report(
            sets,
            CalibrationSettings(levels=(0.9,), resamples=100, target=target),
            cross_validated=True,
            report_steps=steps,
        )
        for target in ("per_step", "whole_path")
    }
    path = report["whole_path"]
    # One λ per method and fold, the largest out-of-fold path gauge's order statistic.
    assert (path.lambdas.groupby(["method", "fold"])["lambda"].nunique() == 1).all()
    gauges = np.stack(sets["gauge_per_step"].to_numpy())
    for method in ("physics", "m"):
        pick = (sets["method"] == method).to_numpy()
        largest, fold = gauges[pick].max(axis=1), sets.loc[pick, "fold"].to_numpy()
        lam = {
            f: np.sort(largest[fold != f])[int(np.ceil(49 * 0.9)) - 1] for f in range(5)
        }  # 48 other instances: rank ⌈49·0.9⌉ = 45
        inside = np.mean([g <= lam[f] for g, f in zip(largest, fold, strict=True)])
        row = path.summary[(path.summary["method"] == method) & (path.summary["step"] == 12)]
        assert float(row["path_coverage"].iloc[0]) == pytest.approx(inside)
        assert path.metrics[f"{method}.path_coverage_90"]["value"] == pytest.approx(inside)
        for f in range(5):
            chosen = path.lambdas[
                (path.lambdas["method"] == method) & (path.lambdas["fold"] == str(f))
            ]
            assert set(chosen["lambda"]) == {lam[f]}
        # One λ covers the path at least as often as per-step λ at every step does.
        per_step = report["per_step"].summary
        before = per_step[(per_step["method"] == method) & (per_step["step"] == 12)]
        assert float(before["path_coverage"].iloc[0]) < inside
    assert "whole_path" in path.markdown and "per_step" in report["per_step"].markdown
    assert "path 1…k" in path.markdown
    with pytest.raises(ParameterError, match=r"calibration\.target"):
        CalibrationSettings.from_params({"target": "path"})
