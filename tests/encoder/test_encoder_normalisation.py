"""Input normalisation: fitted on real steps, position frames, padding kept at zero, round trip."""

from __future__ import annotations

import numpy as np
import pytest

from ped_pipeline.encoder import Normaliser, fit_normaliser


def chunks(seed: int = 0):
    rng = np.random.default_rng(seed)
    values = rng.normal(
        loc=[10, -5, 1, 0, 0, 0], scale=[3, 2, 0.5, 0.5, 0.1, 0.1], size=(40, 50, 6)
    )
    padding = np.zeros((40, 50), dtype=bool)
    padding[::2, 30:] = True
    values[padding] = 0.0
    return values, padding


def test_standard_fit_uses_real_steps_only():
    values, padding = chunks()
    norm = fit_normaliser(values, padding, "standard", "absolute")
    np.testing.assert_allclose(norm.mean, values[~padding].mean(axis=0))
    np.testing.assert_allclose(norm.std, values[~padding].std(axis=0))
    out = norm.transform(values, padding)
    assert out.dtype == np.float32
    assert (out[padding] == 0).all()
    np.testing.assert_allclose(out[~padding].mean(axis=0), 0, atol=1e-5)
    np.testing.assert_allclose(out[~padding].std(axis=0), 1, atol=1e-4)


def test_chunk_start_frame_subtracts_row_zero_positions():
    values, padding = chunks()
    norm = fit_normaliser(values, padding, "none", "chunk_start")
    assert norm.mean == [0.0] * 6 and norm.std == [1.0] * 6
    out = norm.transform(values, padding)
    assert (out[:, 0, :2] == 0).all()
    np.testing.assert_allclose(out[:, 5, :2], values[:, 5, :2] - values[:, 0, :2], rtol=1e-6)
    np.testing.assert_allclose(out[:, 5, 2:], values[:, 5, 2:], rtol=1e-6)  # velocities untouched
    assert (out[padding] == 0).all()


def test_round_trip_and_errors():
    values, padding = chunks()
    norm = fit_normaliser(values, padding)
    again = Normaliser.from_dict(norm.to_dict())
    np.testing.assert_array_equal(again.transform(values, padding), norm.transform(values, padding))
    with pytest.raises(ValueError, match="no real"):
        fit_normaliser(np.zeros((0, 50, 6)), np.zeros((0, 50), bool))
    with pytest.raises(ValueError, match="method"):
        fit_normaliser(values, padding, "minmax")
    with pytest.raises(ValueError, match="position_frame"):
        Normaliser(position_frame="relative")
    with pytest.raises(ValueError, match="fitted on 6 features"):
        norm.transform(values[:, :, :4], padding)


def test_constant_feature_gets_unit_scale():
    values, padding = chunks()
    values[:, :, 4] = 0.0
    norm = fit_normaliser(values, padding)
    assert norm.std[4] == 1.0
