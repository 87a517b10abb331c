"""reachable_sets_batch: B pedestrians in one recursion equal B calls of reachable_sets (support
functions to 1e-9), with shared and own histories, every option set of the benchmark."""

from __future__ import annotations

import numpy as np
import pytest

from ped_pipeline.reachability import ReachabilityOptions, reachable_sets
from ped_pipeline.reachability.data_driven import (
    BUCKET_SPREAD,
    prepare_history,
    reachable_sets_batch,
)

from .test_data_driven import walks
from .test_zonotope import directions

OPTIONS = {
    "defaults": {},
    "paper": {"input_definition": "measured", "input_set": "signed_max", "noise": "paper",
              "frame": "absolute"},
    "quantile": {"input_definition": "measured", "noise_quantile": 0.9},
    "zp_reduction": {"input_definition": "measured", "zp_reduction": 5},
    "explicit_noise": {"noise": ((0.01, 0.0), (0.0, 0.02)), "order": 10},
}  # fmt: skip


@pytest.mark.parametrize("name", OPTIONS)
def test_a_batch_equals_one_call_per_pedestrian(rng, name):
    options = ReachabilityOptions(**OPTIONS[name])
    # sizes in different buckets (T of 3 … 60 chunks), one history shared by two pedestrians
    histories = [walks(rng, k=k) for k in (3, 12, 14, 60)]
    prepared = [prepare_history(h, 30, options) for h in histories]
    prepared.append(prepared[1])
    histories.append(histories[1])
    p0 = rng.normal(scale=20.0, size=(5, 2))
    batch = reachable_sets_batch(prepared, p0, 30, options)
    dirs = directions(64)
    assert len(batch) == 5 and 60 * 49 > BUCKET_SPREAD * 3 * 49
    for history, p, got in zip(histories, p0, batch, strict=True):
        one = reachable_sets(history, p, steps=30, options=options)
        assert got.T == one.T and got.finite
        assert got.residual_share == pytest.approx(one.residual_share, abs=1e-12)
        np.testing.assert_allclose(got.s, one.s, rtol=1e-9, atol=1e-12)
        for a, b in zip(got.sets, one.sets, strict=True):
            h = b.support(dirs)  # to 1e-9 of the set's reach (a support near 0 has no digits)
            np.testing.assert_allclose(a.support(dirs), h, rtol=1e-9, atol=1e-9 * abs(h).max())


def test_a_history_prepared_with_other_options_is_refused(rng):
    prepared = prepare_history(walks(rng, k=3), 48, ReachabilityOptions())
    with pytest.raises(ValueError, match="other options or steps"):
        reachable_sets_batch([prepared], np.zeros((1, 2)), 48, ReachabilityOptions(order=5))
    with pytest.raises(ValueError, match="1 histories but 2 positions"):
        reachable_sets_batch([prepared], np.zeros((2, 2)), 48)


def test_finite_says_whether_every_set_is_finite(rng):
    """``ReachabilityResult.finite`` (from the batch's arrays) agrees with the sets themselves."""
    history = walks(rng, k=6)
    fast = history.copy()
    fast[:, :, 2:4] *= 1e305  # measured inputs that overflow the sets to ±inf
    with np.errstate(over="ignore", invalid="ignore"):
        for h, expected in ((history, True), (fast, False)):
            result = reachable_sets(h, np.zeros(2), steps=12, input_definition="measured")
            every = all(np.isfinite(z.center).all() and np.isfinite(z.generators).all()
                        for z in result.sets)  # fmt: skip
            assert result.finite is expected and every is expected
