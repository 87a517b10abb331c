"""Locally adaptive calibration (ped_pipeline.evaluation.adaptive): the difficulty is fitted on
train tracks only (moving the other tracks' futures changes nothing), λ is the order statistic of
the normalised gauges (derived here with numpy), and coverage holds on an exchangeable example."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import brentq
from scipy.stats import norm

from ped_pipeline.evaluation.adaptive import (
    ADAPTIVE_SUFFIX,
    adaptive_sets,
    difficulty_features,
    difficulty_table,
    difficulty_tracks,
    fit_difficulty,
    fit_fold_difficulties,
    proxy_area_ratio,
    with_adaptive,
)
from ped_pipeline.evaluation.bootstrap import calibration_summary
from ped_pipeline.evaluation.calibration import (
    AdaptiveSettings,
    calibrate,
    gauge_table,
    split_conformal,
)
from ped_pipeline.selection.folds import plan_folds
from ped_pipeline.selection.instances import build_instances
from ped_pipeline.selection.settings import SelectionSettings
from ped_pipeline.trajectories.chunking import chunk_tracks

DT = 0.1
SMALL = AdaptiveSettings(
    enabled=True,
    features=("speed", "acceleration", "heading_change", "window_speed", "motion"),
    v0_rows=4,
    quantiles=(0.5,),
    exponents=(1.0,),
    step_stride=4,
    max_iter=15,
    min_samples_leaf=5,
)


def _tracks(n_tracks: int, rows: int = 250, seed: int = 3) -> pd.DataFrame:
    """Pedestrians that walk, stand or start walking, with jitter: instances of every kind."""
    rng = np.random.default_rng(seed)
    parts = []
    for j in range(n_tracks):
        speed = np.where(np.arange(rows) < rng.integers(0, rows), 0.0, 1.0 + 0.5 * (j % 3))
        heading = rng.uniform(-np.pi, np.pi) + np.cumsum(rng.normal(0, 0.02, rows))
        step = speed[:, None] * DT * np.c_[np.cos(heading), np.sin(heading)]
        xy = np.cumsum(step, axis=0) + rng.normal(0, 0.01, (rows, 2))
        parts.append(
            pd.DataFrame(
                {
                    "intersection": "X",
                    "recording": "X/r",
                    "track_id": f"X/r/P{j}",
                    "frame": np.arange(rows),
                    "t": np.arange(rows) * DT,
                    "x": xy[:, 0],
                    "y": xy[:, 1],
                    "vx": np.gradient(xy[:, 0], DT),
                    "vy": np.gradient(xy[:, 1], DT),
                    "ax": 0.0,
                    "ay": 0.0,
                }
            )
        )
    return pd.concat(parts, ignore_index=True)


@pytest.fixture(scope="module")
def world():
    """instances, chunks, chunk_context and the split of 24 synthetic pedestrians."""
    tracks = _tracks(24)
    chunks, _ = chunk_tracks(tracks, 50, 2)
    instances = build_instances(tracks, horizon=12)
    splits = np.array(["train", "validation", "test"])[np.arange(24) % 3]
    split = pd.DataFrame(
        {"track_id": [f"X/r/P{j}" for j in range(24)], "split": splits, "intersection": "X"}
    )
    ends = chunks[chunks["step"] == 49]
    walking = np.hypot(ends["vx"], ends["vy"]) >= 0.3
    context = pd.DataFrame(
        {"chunk_id": ends["chunk_id"], "motion": np.where(walking, "walking", "standing")}
    )
    return instances, chunks, context, split


def _moved(instances: pd.DataFrame, tracks: set, seed: int = 0) -> pd.DataFrame:
    """``instances`` with the futures (truth) of ``tracks`` moved by a random offset each."""
    rng = np.random.default_rng(seed)
    out = instances.copy()
    pick = out["track_id"].isin(tracks).to_numpy()
    for column in ("truth_x", "truth_y"):
        out.loc[pick, column] = pd.Series(
            [np.asarray(v) + rng.normal(0, 3.0) for v in out.loc[pick, column]],
            index=out.index[pick],
        )
    return out


def _difficulties(world, instances, settings, rows, *, per_fold):
    """The difficulty models of ``instances`` and the difficulties of ``rows`` (by instance)."""
    _, chunks, context, split = world
    tracks = difficulty_tracks(instances, split, settings)
    models = fit_fold_difficulties(instances, chunks, context, tracks, settings=SMALL, dt=DT)
    table = difficulty_table(
        models, rows, instances, chunks, context, dt=DT, per_fold=per_fold
    ).sort_values("instance_id")
    return models, np.stack(table["difficulty_per_step"].to_numpy())


@pytest.mark.integration  # fits three difficulty models (about 1.5 s)
def test_split_difficulty_never_fitted_on_calibration_or_calibrated_tracks(world):
    instances, _, _, split = world
    settings = SelectionSettings(cv_folds=None)
    evaluated = split["track_id"][split["split"] != "train"]
    rows = instances[instances["track_id"].isin(set(evaluated))].assign(fold=0)
    models, before = _difficulties(world, instances, settings, rows, per_fold=False)
    assert set(models) == {"validation"}
    assert not set(models["validation"].tracks) & set(evaluated)
    moved = _moved(instances, set(evaluated))
    _, after = _difficulties(world, moved, settings, rows, per_fold=False)
    assert np.array_equal(before, after)  # the validation and test futures are never read
    train = set(split["track_id"][split["split"] == "train"])
    _, changed = _difficulties(world, _moved(instances, train), settings, rows, per_fold=False)
    assert not np.allclose(before, changed)  # the train futures are: the check can fail


@pytest.mark.integration  # fits eight difficulty models (about 3 s)
def test_cv_difficulty_of_a_fold_never_fitted_on_its_tracks(world):
    instances, chunks, context, split = world
    settings = SelectionSettings(cv_folds=3, seed=1)
    tracks = difficulty_tracks(instances, split, settings)
    assert set(tracks) == {"0", "1", "2", "all"}
    evaluated, _ = plan_folds(instances, split, settings)
    fold_zero = set(evaluated["track_id"][evaluated["fold"] == 0])
    rows = evaluated[["instance_id", "track_id", "fold"]]
    moved = _moved(instances, fold_zero)
    models = fit_fold_difficulties(instances, chunks, context, tracks, settings=SMALL, dt=DT)
    moved_models = fit_fold_difficulties(moved, chunks, context, tracks, settings=SMALL, dt=DT)
    before = difficulty_table(models, rows, instances, chunks, context, dt=DT, per_fold=True)
    after = difficulty_table(moved_models, rows, instances, chunks, context, dt=DT, per_fold=True)
    own = before["fold"] == "0"
    assert own.any() and not fold_zero & set(models["0"].tracks)
    d_before = np.stack(before["difficulty_per_step"].to_numpy())
    d_after = np.stack(after["difficulty_per_step"].to_numpy())
    assert np.array_equal(d_before[own.to_numpy()], d_after[own.to_numpy()])
    assert not np.allclose(d_before[~own.to_numpy()], d_after[~own.to_numpy()])


def _sets(ids, tracks, gauge, area, *, split=None):
    """``reachable_sets`` rows of one method, one per instance (gauge, area (n, S))."""
    out = pd.DataFrame(
        {
            "instance_id": ids,
            "track_id": tracks,
            "fold": 0,
            "method": "physics",
            "gauge_per_step": list(gauge),
            "area_per_step": list(area),
        }
    )
    return out if split is None else out.assign(split=split)


def test_adaptive_lambda_is_the_order_statistic_of_the_normalised_gauges():
    rng = np.random.default_rng(11)
    n_cal, n_test, steps = 39, 25, 3
    n = n_cal + n_test
    ids = [f"X/r/P{i}#0" for i in range(n)]
    gauge, area = rng.exponential(1.0, (n, steps)), rng.uniform(1.0, 4.0, (n, steps))
    d = rng.uniform(0.5, 2.0, (n, steps))
    split = np.r_[["validation"] * n_cal, ["test"] * n_test]
    sets = _sets(ids, [i.split("#")[0] for i in ids], gauge, area, split=split)
    difficulty = pd.DataFrame(
        {"instance_id": ids, "fold": "validation", "difficulty_per_step": list(d)}
    )
    both = with_adaptive(sets, difficulty)
    assert sorted(both["method"].unique()) == ["physics", "physics" + ADAPTIVE_SUFFIX]
    test_rows = gauge_table(both[both["split"] == "test"])
    cal_rows = gauge_table(both[both["split"] == "validation"])
    lambdas, _ = calibrate(test_rows, [0.9], calibration=cal_rows)
    lam = lambdas.query("method == 'physics_adaptive'").set_index("step")["lambda"]
    normalised = gauge[:n_cal] / d[:n_cal]
    rank = math.ceil((n_cal + 1) * 0.9)  # 36 of 39
    for k in range(1, steps + 1):
        assert lam[k] == np.sort(normalised[:, k - 1])[rank - 1]
    summary = calibration_summary(test_rows, [0.9], calibration=cal_rows, resamples=2)
    row = summary.query("method == 'physics_adaptive' and step == @steps").iloc[0]
    test = slice(n_cal, n)
    lam_k = lam[steps]
    assert row["coverage"] == pytest.approx(np.mean(gauge[test, -1] <= lam_k * d[test, -1]))
    scaled = (lam_k * d[test, -1]) ** 2 * area[test, -1]  # the set scaled by λ·d about its centre
    assert row["mean_area"] == pytest.approx(scaled.mean())
    plain = summary.query("method == 'physics' and step == @steps").iloc[0]
    assert row["area_ratio_to_physics"] == pytest.approx(scaled.mean() / plain["mean_area"])


def test_adaptive_sets_need_a_difficulty_per_instance_and_step():
    sets = _sets(["a#0"], ["a"], np.ones((1, 3)), np.ones((1, 3)))
    with pytest.raises(ValueError, match="no difficulty for instance a#0"):
        adaptive_sets(
            sets, pd.DataFrame({"instance_id": ["b#0"], "difficulty_per_step": [[1.0] * 3]})
        )
    with pytest.raises(ValueError, match="difficulties of 2 steps for sets of 3"):
        adaptive_sets(
            sets, pd.DataFrame({"instance_id": ["a#0"], "difficulty_per_step": [[1.0] * 2]})
        )
    with pytest.raises(ValueError, match="calibration.adaptive.features must name"):
        AdaptiveSettings(features=("colour",))
    one = pd.DataFrame({"instance_id": ["a#0"], "chunk_id": ["a#0"]})
    values = {"a#0": np.zeros((50, 2))}
    no_region = pd.DataFrame({"chunk_id": ["a#0"], "motion": ["walking"]})
    with pytest.raises(ValueError, match=r"names \['region'\], which chunk_context lacks"):
        difficulty_features(one, values, no_region, AdaptiveSettings(features=("region",)), DT)


def test_coverage_holds_on_an_exchangeable_heteroscedastic_example():
    """Standing and walking pedestrians whose gauges differ in scale by 6×: the difficulty fitted
    on train instances, λ on calibration ones, coverage measured on fresh test ones."""
    rng = np.random.default_rng(5)
    steps, level = 2, 0.9

    def draw(n):
        walking = rng.random(n) < 0.5
        features = pd.DataFrame(
            {
                "speed": np.where(walking, 1.3, 0.0) + rng.normal(0, 0.05, n),
                "motion": np.where(walking, "walking", "standing"),
            }
        )
        scale = np.where(walking, 0.3, 1.8)[:, None] * np.arange(1, steps + 1)
        return features, np.abs(rng.normal(0, 1, (n, steps))) * scale

    settings = AdaptiveSettings(
        features=("speed", "motion"),
        quantiles=(0.5,),
        exponents=(1.0,),
        step_stride=1,
        max_iter=20,
        min_samples_leaf=20,
    )
    train_x, train_r = draw(2000)
    model = fit_difficulty(train_x, train_r, settings, np.arange(2000).astype(str))
    cal_x, cal_g = draw(1000)
    test_x, test_g = draw(20000)
    d_cal, d_test = model.predict(cal_x), model.predict(test_x)

    def lambdas(gauge):
        table = pd.DataFrame(
            {
                "instance_id": np.repeat(np.arange(len(gauge)).astype(str), steps),
                "track_id": np.repeat(np.arange(len(gauge)).astype(str), steps),
                "fold": 0,
                "method": "m",
                "step": np.tile(np.arange(1, steps + 1), len(gauge)),
                "gauge": gauge.ravel(),
                "area": 1.0,
            }
        )
        return split_conformal(table, [level]).sort_values("step")["lambda"].to_numpy()

    lam_plain, lam_adaptive = lambdas(cal_g), lambdas(cal_g / d_cal)
    coverage = (test_g <= lam_adaptive * d_test).mean(axis=0)
    assert np.all(coverage >= level - 0.015) and np.all(coverage <= level + 0.03)
    adaptive_area = ((lam_adaptive * d_test) ** 2).mean(axis=0)  # unit sets scaled by λ·d
    assert np.all(adaptive_area < 0.8 * lam_plain**2)  # smaller at equal coverage


def test_the_inner_selection_keeps_plain_calibration_when_the_difficulty_is_uninformative():
    """γ = 0 is plain calibration (objective 1 by construction); a difficulty proportional to the
    true scale scores below 1, a constant one exactly 1 (λ scales inversely)."""
    rng = np.random.default_rng(8)
    scale = np.where(rng.random(3000) < 0.5, 0.3, 1.8)[:, None] * np.ones((1, 2))
    residuals = np.abs(rng.normal(0, 1, (3000, 2))) * scale
    assert proxy_area_ratio(residuals, np.full_like(residuals, 7.0), 0.95) == pytest.approx(1.0)
    # the population value: half-normal gauges, λ = the 95 % quantile of |Z| (adaptive) or of
    # the equal mixture of scales 0.3 and 1.8 (plain)
    mixture = brentq(lambda x: norm.cdf(x / 0.3) + norm.cdf(x / 1.8) - 1.95, 0.1, 10.0)
    expected = norm.ppf(0.975) ** 2 * (0.3**2 + 1.8**2) / 2 / mixture**2
    assert proxy_area_ratio(residuals, scale, 0.95) == pytest.approx(expected, abs=0.04)
    settings = AdaptiveSettings(
        features=("speed",), exponents=(0.0, 1.0), quantiles=(0.5,), step_stride=1, max_iter=10
    )
    ids = np.arange(3000).astype(str)
    informative = fit_difficulty(pd.DataFrame({"speed": scale[:, 0]}), residuals, settings, ids)
    assert informative.exponent == 1.0
    assert informative.selection.set_index("exponent").loc[0.0, "objective"] == pytest.approx(1.0)
    noise = pd.DataFrame({"speed": rng.normal(0, 1, 3000)})
    uninformative = fit_difficulty(noise, residuals, settings, ids)
    assert uninformative.exponent == 0.0
    assert np.all(uninformative.predict(noise.iloc[:5]) == 1.0)  # d^0: the plain sets
