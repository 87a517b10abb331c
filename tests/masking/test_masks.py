"""Noise masks: statistics of both distributions, modes, padding, hardening, seeded validation masks."""

from __future__ import annotations

import numpy as np
import pytest

from ped_pipeline.masking import (
    MaskingConfig,
    bernoulli_mask,
    geometric_mask,
    hardening_schedule,
    noise_mask,
    validation_masks,
)


def run_lengths(mask: np.ndarray) -> np.ndarray:
    """Lengths of the True runs along axis 1 of a 2-D array (vectorised)."""
    padded = np.pad(mask.astype(np.int8), ((0, 0), (1, 1)))
    edges = np.diff(padded, axis=1)
    starts = np.argwhere(edges == 1)
    ends = np.argwhere(edges == -1)
    return ends[:, 1] - starts[:, 1]


def padding_of(n: int, length: int, real: np.ndarray) -> np.ndarray:
    return np.arange(length)[None, :] >= real[:, None]


@pytest.mark.parametrize("ratio", [0.1, 0.3])
def test_bernoulli_ratio(ratio):
    mask = bernoulli_mask((4000, 50), ratio, np.random.default_rng(0))
    assert mask.mean() == pytest.approx(ratio, abs=0.01)
    # independent steps: mean run length 1 / (1 - r)
    assert run_lengths(mask).mean() == pytest.approx(1 / (1 - ratio), rel=0.05)


@pytest.mark.parametrize(("ratio", "mean_length"), [(0.15, 3.0), (0.3, 8.0)])
def test_geometric_ratio_and_mean_run_length(ratio, mean_length):
    mask = geometric_mask((4000, 200), ratio, mean_length, np.random.default_rng(1))
    assert mask.mean() == pytest.approx(ratio, abs=0.01)
    runs = run_lengths(mask[:, 20:-20])  # away from the ends, where runs are cut
    interior = runs[runs < 150]
    assert interior.mean() == pytest.approx(mean_length, rel=0.08)


def test_geometric_extremes():
    rng = np.random.default_rng(0)
    assert not geometric_mask((5, 50), 0.0, 3, rng).any()
    assert geometric_mask((5, 50), 1.0, 3, rng).all()


def test_concurrent_hides_whole_steps_and_separate_draws_each_feature():
    padding = np.zeros((500, 50), dtype=bool)
    rng = np.random.default_rng(2)
    concurrent = noise_mask(padding, 6, 0.2, rng, mode="concurrent")
    separate = noise_mask(padding, 6, 0.2, rng, mode="separate")
    assert concurrent.shape == separate.shape == (500, 50, 6)
    assert (concurrent == concurrent[:, :, :1]).all()
    assert not (separate == separate[:, :, :1]).all()
    assert concurrent.mean() == pytest.approx(0.2, abs=0.01)
    assert separate.mean() == pytest.approx(0.2, abs=0.01)


@pytest.mark.parametrize("distribution", ["bernoulli", "geometric"])
@pytest.mark.parametrize("mode", ["concurrent", "separate"])
def test_padding_never_masked(distribution, mode):
    rng = np.random.default_rng(3)
    padding = padding_of(300, 50, rng.integers(2, 51, 300))
    mask = noise_mask(padding, 6, 0.5, rng, distribution=distribution, mode=mode, mean_length=5)
    assert not mask[padding].any()
    real = mask[~padding]
    assert real.mean() == pytest.approx(0.5, abs=0.03)


def test_noise_mask_rejects_bad_arguments():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="distribution"):
        noise_mask(np.zeros((2, 5), bool), 6, 0.1, rng, distribution="poisson")
    with pytest.raises(ValueError, match="mode"):
        noise_mask(np.zeros((2, 5), bool), 6, 0.1, rng, mode="diagonal")
    with pytest.raises(ValueError, match=r"\(N, L\)"):
        noise_mask(np.zeros(5, bool), 6, 0.1, rng)
    with pytest.raises(ValueError, match="ratio"):
        MaskingConfig(ratio=1.5)
    with pytest.raises(ValueError, match="mean_length"):
        MaskingConfig(mean_length=0.5)


def test_hardening_schedule_steps_every_harden_every_epochs():
    schedule = hardening_schedule(45, MaskingConfig())  # paper: r 0.1, +0.05 / 10 epochs
    ratios = [round(e["ratio"], 6) for e in schedule]
    lengths = [e["mean_length"] for e in schedule]
    assert ratios[:10] == [0.1] * 10
    assert ratios[10:20] == [0.15] * 10
    assert ratios[40] == 0.3
    assert lengths[0] == 3.0 and lengths[10] == 4.0 and lengths[40] == 7.0
    assert [e["stage"] for e in schedule][::10] == [0, 1, 2, 3, 4]


def test_hardening_caps_and_off():
    capped = hardening_schedule(300, MaskingConfig(ratio=0.1, ratio_max=0.3, harden_every=1))
    assert max(e["ratio"] for e in capped) == pytest.approx(0.3)
    assert max(e["mean_length"] for e in capped) == 20.0
    off = hardening_schedule(30, MaskingConfig(harden=False))
    assert {e["ratio"] for e in off} == {0.1} and {e["stage"] for e in off} == {0}
    with pytest.raises(ValueError, match="n_epochs"):
        hardening_schedule(0, MaskingConfig())


def test_validation_masks_are_seeded_and_follow_the_first_stage():
    padding = padding_of(200, 50, np.full(200, 40))
    config = MaskingConfig()
    schedule = hardening_schedule(37, config)
    first = validation_masks(padding, 6, schedule, config, seed=7)
    again = validation_masks(padding, 6, schedule, config, seed=7)
    other = validation_masks(padding, 6, schedule, config, seed=8)
    assert first.shape == (1, 200, 50, 6)
    assert np.array_equal(first, again) and not np.array_equal(first, other)
    assert first[0][~padding].mean() == pytest.approx(0.1, abs=0.02)

    hardened = MaskingConfig(harden_validation=True)
    per_stage = validation_masks(padding, 6, hardening_schedule(37, hardened), hardened, seed=7)
    assert per_stage.shape[0] == 4  # stages 0..3 in 37 epochs
    shares = [m[~padding].mean() for m in per_stage]
    assert shares == sorted(shares) and shares[-1] == pytest.approx(0.25, abs=0.03)
