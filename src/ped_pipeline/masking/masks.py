"""Noise masks for the masked-reconstruction task (Zerveas et al. 2021), and their hardening.

A mask is a boolean array shaped like the values, (N, L, F), **True where a value is hidden** from
the model. Padded steps are never masked. Two distributions:

- ``bernoulli``: every time step (``concurrent``) or every value (``separate``) is hidden
  independently with probability ``ratio`` (the paper's choice).
- ``geometric``: Zerveas' two-state Markov chain along time. Masked runs have a geometric length of
  mean ``mean_length``; unmasked runs have mean ``mean_length · (1 − ratio) / ratio``, so the expected
  hidden share is ``ratio``.

The hardening schedule makes the task harder as training goes on: every ``harden_every`` epochs
``ratio += ratio_step`` (at most ``ratio_max``) and ``mean_length += length_step`` (at most
``length_max``).
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from ped_pipeline.parameter_model import section

DISTRIBUTIONS = ("bernoulli", "geometric")
MODES = ("concurrent", "separate")


@section("train.masking")
class MaskingSettings:
    """``train.masking``: every masking setting; defaults are the paper's (docs/method.md §3).
    The keys' meanings: conf/base/parameters_train.yml and this module's docstring."""

    distribution: str = "bernoulli"
    mode: str = "concurrent"
    ratio: float = 0.1
    mean_length: float = 3.0
    harden: bool = True
    harden_every: int = 10
    ratio_step: float = 0.05
    ratio_max: float = 1.0
    length_step: float = 1.0
    length_max: float = 20.0
    harden_validation: bool = False

    def __post_init__(self) -> None:
        if self.distribution not in DISTRIBUTIONS:
            raise ValueError(
                f"masking.distribution={self.distribution!r}: expected one of {DISTRIBUTIONS}"
            )
        if self.mode not in MODES:
            raise ValueError(f"masking.mode={self.mode!r}: expected one of {MODES}")
        if not 0.0 <= self.ratio <= 1.0 or not 0.0 <= self.ratio_max <= 1.0:
            raise ValueError(
                f"masking.ratio={self.ratio} and ratio_max={self.ratio_max} must lie in [0, 1]"
            )
        if self.mean_length < 1.0:
            raise ValueError(f"masking.mean_length={self.mean_length} must be >= 1 (steps)")
        if self.harden_every < 1:
            raise ValueError(f"masking.harden_every={self.harden_every} must be >= 1")

    def to_dict(self) -> dict:
        return asdict(self)


MaskingConfig = MaskingSettings  # the former name (documented)


def bernoulli_mask(shape: tuple[int, ...], ratio: float, rng: np.random.Generator) -> np.ndarray:
    """Independent draws: each element is True (hidden) with probability ``ratio``."""
    return rng.random(shape) < ratio


def geometric_mask(
    shape: tuple[int, ...], ratio: float, mean_length: float, rng: np.random.Generator
) -> np.ndarray:
    """Markov-chain runs along axis 1 (time) of ``shape`` = (N, L, ...).

    State "hidden" is left with probability p_m = 1 / mean_length, state "shown" with
    p_u = p_m · ratio / (1 − ratio); the first step is hidden with probability ``ratio`` (the chain's
    stationary share). p_u is capped at 1, so a ratio above mean_length / (mean_length + 1) hides
    less than asked. Vectorised over every sequence; the loop runs over the L time steps only.
    """
    if ratio <= 0.0:
        return np.zeros(shape, dtype=bool)
    if ratio >= 1.0:
        return np.ones(shape, dtype=bool)
    p_m = 1.0 / mean_length
    p_u = min(1.0, p_m * ratio / (1.0 - ratio))
    n_steps = shape[1]
    other = (shape[0], *shape[2:])
    draws = rng.random((n_steps, *other))  # one uniform per (step, sequence)
    mask = np.empty((n_steps, *other), dtype=bool)
    state = draws[0] < ratio
    mask[0] = state
    for t in range(1, n_steps):
        # hidden stays hidden unless the draw falls below p_m; shown turns hidden below p_u
        state = np.where(state, draws[t] >= p_m, draws[t] < p_u)
        mask[t] = state
    return np.moveaxis(mask, 0, 1)


def noise_mask(
    padding: np.ndarray,
    n_features: int,
    ratio: float,
    rng: np.random.Generator,
    *,
    distribution: str = "bernoulli",
    mode: str = "concurrent",
    mean_length: float = 3.0,
) -> np.ndarray:
    """A mask (N, L, F) for chunks with ``padding`` (N, L): True = hidden; padded steps never hidden.

    ``concurrent`` hides all features of a step together, ``separate`` draws each feature on its own.
    """
    padding = np.asarray(padding, dtype=bool)
    if padding.ndim != 2:
        raise ValueError(f"noise_mask: padding must be (N, L), got shape {padding.shape}")
    if distribution not in DISTRIBUTIONS:
        raise ValueError(
            f"noise_mask: distribution={distribution!r}: expected one of {DISTRIBUTIONS}"
        )
    if mode not in MODES:
        raise ValueError(f"noise_mask: mode={mode!r}: expected one of {MODES}")
    n, length = padding.shape
    shape = (n, length, 1) if mode == "concurrent" else (n, length, n_features)
    if distribution == "bernoulli":
        mask = bernoulli_mask(shape, ratio, rng)
    else:
        mask = geometric_mask(shape, ratio, mean_length, rng)
    mask = np.broadcast_to(mask, (n, length, n_features))
    return mask & ~padding[:, :, None]


def hardening_schedule(n_epochs: int, config: MaskingConfig) -> list[dict]:
    """Masking ratio and mean masked length of every epoch (0-based), with its hardening stage.

    Stage s = epoch // harden_every (0 when hardening is off): ratio = min(ratio_max, ratio + s ·
    ratio_step), mean_length = min(length_max, mean_length + s · length_step).
    """
    if n_epochs < 1:
        raise ValueError(f"hardening_schedule: n_epochs={n_epochs} must be >= 1")
    epochs = np.arange(n_epochs)
    stage = epochs // config.harden_every if config.harden else np.zeros_like(epochs)
    ratio = np.minimum(
        max(config.ratio_max, config.ratio), config.ratio + stage * config.ratio_step
    )
    length = np.minimum(
        max(config.length_max, config.mean_length), config.mean_length + stage * config.length_step
    )
    return [
        {"epoch": int(e), "stage": int(s), "ratio": round(float(r), 10), "mean_length": float(m)}
        for e, s, r, m in zip(epochs, stage, ratio, length, strict=True)
    ]


def validation_masks(
    padding: np.ndarray, n_features: int, schedule: list[dict], config: MaskingConfig, seed: int
) -> np.ndarray:
    """Fixed validation masks (S, N, L, F): one per hardening stage when ``harden_validation``, else
    one (S = 1) drawn with the first epoch's settings. Seeded: the same seed gives the same masks."""
    stages = sorted({entry["stage"] for entry in schedule}) if config.harden_validation else [0]
    first = {entry["stage"]: entry for entry in reversed(schedule)}
    masks = []
    for stage in stages:
        entry = first[stage]
        rng = np.random.default_rng([seed, stage])
        masks.append(
            noise_mask(
                padding,
                n_features,
                entry["ratio"],
                rng,
                distribution=config.distribution,
                mode=config.mode,
                mean_length=entry["mean_length"],
            )
        )
    return np.stack(masks)
