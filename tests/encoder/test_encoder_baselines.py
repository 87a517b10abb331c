"""Model-free fills of hidden values and the masked MSE used by the learning check."""

from __future__ import annotations

import numpy as np
import pytest

from ped_pipeline.encoder import chunk_mean_fill, interpolation_fill, learning_check, masked_mse


def test_interpolation_is_exact_on_linear_signals_and_holds_at_the_ends():
    steps = np.arange(10, dtype=float)
    values = np.stack([2.0 * steps + 1.0, -steps], axis=-1)[None]  # (1, 10, 2)
    padding = np.zeros((1, 10), dtype=bool)
    padding[0, 8:] = True
    values[0, 8:] = 0.0
    mask = np.zeros((1, 10, 2), dtype=bool)
    mask[0, 2:5, 0] = True  # an interior run
    mask[0, 0:2, 1] = True  # a run at the start: nearest shown value
    mask[0, 6:8, 1] = True  # a run at the end of the real steps (padding after it)
    filled = interpolation_fill(values, padding, mask)
    np.testing.assert_allclose(filled[0, 2:5, 0], values[0, 2:5, 0])
    np.testing.assert_allclose(filled[0, 0:2, 1], [-2.0, -2.0])
    np.testing.assert_allclose(filled[0, 6:8, 1], [-5.0, -5.0])
    np.testing.assert_array_equal(filled[~mask], values[~mask])


def test_interpolation_with_nothing_shown_falls_back_to_zero():
    values = np.ones((1, 4, 1))
    mask = np.ones((1, 4, 1), dtype=bool)
    assert (interpolation_fill(values, np.zeros((1, 4), bool), mask) == 0).all()


def test_chunk_mean_uses_shown_real_values_of_the_chunk():
    values = np.array([[[1.0], [3.0], [100.0], [0.0]]])
    padding = np.array([[False, False, False, True]])
    mask = np.array([[[False], [False], [True], [False]]])
    filled = chunk_mean_fill(values, padding, mask)
    assert filled[0, 2, 0] == pytest.approx(2.0)


def test_masked_mse_counts_hidden_real_values_only():
    target = np.zeros((2, 3, 2))
    prediction = np.ones((2, 3, 2))
    padding = np.array([[False, False, True], [False, False, False]])
    mask = np.zeros((2, 3, 2), dtype=bool)
    mask[0, 2, :] = True  # padded: ignored
    mask[1, 0, 0] = True
    prediction[1, 0, 0] = 3.0
    overall, per_feature = masked_mse(prediction, target, mask, padding)
    assert overall == pytest.approx(9.0)
    assert per_feature[0] == pytest.approx(9.0) and np.isnan(per_feature[1])


def test_learning_check_reports_all_three_and_the_verdicts():
    rng = np.random.default_rng(0)
    values = np.cumsum(rng.normal(size=(20, 50, 2)), axis=1)
    padding = np.zeros((20, 50), dtype=bool)
    mask = rng.random((20, 50, 2)) < 0.2
    report = learning_check(values + 0.01, values, padding, mask, ("a", "b"))
    assert report["model_mse"] == pytest.approx(1e-4)
    assert report["model_beats_interpolation"] and report["model_beats_chunk_mean"]
    assert report["interpolation_mse"] < report["chunk_mean_mse"]
    assert set(report["interpolation_mse_per_feature"]) == {"a", "b"}
    assert report["hidden_values"] == int(mask.sum())


def test_learning_check_leaves_out_features_hidden_whole_and_counts_them():
    values = np.zeros((2, 4, 1))
    values[0] = [[1.0], [2.0], [3.0], [4.0]]
    values[1, :2] = [[50.0], [60.0]]  # two real steps, then padding
    padding = np.array([[False] * 4, [False, False, True, True]])
    mask = np.zeros((2, 4, 1), dtype=bool)
    mask[0, 1, 0] = True  # interpolation between 1 and 3: exact
    mask[1, :2, 0] = True  # every real value of the short chunk hidden: nothing to go on
    prediction = values.copy()
    prediction[0, 1, 0] = 2.5  # model error 0.25 on the one scored value
    prediction[1, :2, 0] = 0.0  # a huge error that must not count
    report = learning_check(prediction, values, padding, mask)
    assert (report["hidden_values"], report["scored_values"], report["unscored_values"]) == (
        3,
        1,
        2,
    )
    assert report["model_mse"] == pytest.approx(0.25)
    assert report["interpolation_mse"] == pytest.approx(0.0)
    assert report["chunk_mean_mse"] == pytest.approx((8 / 3 - 2.0) ** 2)  # shown: 1, 3, 4
