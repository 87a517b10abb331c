"""The one fit recipe of the encoder: normalisation (fitted on the training chunks) → the masking
schedule and the fixed validation masks → training. Called by the train stage, by the per-fold
encoders of cross-validation and by the benchmark; embeddings then come from
``embed.embed_raw_chunks`` (docs/encoder.md)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ped_pipeline.masking import hardening_schedule, validation_masks

from .model import EncoderConfig
from .normalisation import Normaliser, fit_normaliser
from .train import TrainResult, TrainSettings, train_encoder


@dataclass
class FittedEncoder:
    """What one fit produces: the normaliser, the masking schedule (one stage per epoch), the
    validation masks (S, N, L, F) and the training result (best model, history)."""

    normaliser: Normaliser
    schedule: list[dict]
    validation_masks: np.ndarray
    result: TrainResult


def fit_encoder(
    train_values: np.ndarray,
    train_padding: np.ndarray,
    val_values: np.ndarray,
    val_padding: np.ndarray,
    params: Mapping[str, Any],
    *,
    on_epoch: Callable[[dict], None] | None = None,
) -> FittedEncoder:
    """Fit an encoder on chunks in raw units (N, L, F) with padding (N, L), with the ``train``
    parameters (``normalisation``, ``masking``, ``model`` and the training settings);
    ``on_epoch`` receives each epoch's history entry (``train_encoder``)."""
    settings = TrainSettings.from_params(params)
    norm, masking = settings.normalisation, settings.masking
    normaliser = fit_normaliser(train_values, train_padding, norm.method, norm.position_frame)
    schedule = hardening_schedule(settings.max_epochs, masking)
    masks = validation_masks(
        val_padding, val_values.shape[-1], schedule, masking, seed=settings.seed
    )
    result = train_encoder(
        data_sizes(settings.model, params, train_values),
        masking,
        settings,
        schedule,
        train_values=normaliser.transform(train_values, train_padding),
        train_padding=train_padding,
        val_values=normaliser.transform(val_values, val_padding),
        val_padding=val_padding,
        val_masks=masks,
        on_epoch=on_epoch,
    )
    return FittedEncoder(normaliser, schedule, masks, result)


def data_sizes(model: EncoderConfig, params: Any, values: np.ndarray) -> EncoderConfig:
    """``model`` with the sizes of the chunks ``values`` (N, L, F), facts of the data stated once
    (``chunking.chunk_length`` and the chunks' feature columns): ``max_len`` = L, ``n_features``
    = F. A size the parameters still set (``train.model.max_len`` / ``n_features``, deprecated
    aliases) is kept, so that a mismatch stops the fit naming it."""
    given = (params.get("model") or {}) if isinstance(params, Mapping) else {}
    sizes = {"max_len": int(values.shape[1]), "n_features": int(values.shape[-1])}
    return replace(model, **{k: v for k, v in sizes.items() if k not in given})
