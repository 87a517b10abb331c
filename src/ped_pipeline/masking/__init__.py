"""Noise masks for masked-value reconstruction: Bernoulli and geometric, hardening (no Kedro)."""

from ped_pipeline.masking.masks import (
    DISTRIBUTIONS,
    MODES,
    MaskingConfig,
    MaskingSettings,
    bernoulli_mask,
    geometric_mask,
    hardening_schedule,
    noise_mask,
    validation_masks,
)

__all__ = [
    "DISTRIBUTIONS",
    "MODES",
    "MaskingConfig",
    "MaskingSettings",
    "bernoulli_mask",
    "geometric_mask",
    "hardening_schedule",
    "noise_mask",
    "validation_masks",
]
