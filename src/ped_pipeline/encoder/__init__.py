"""The trajectory encoder: model, normalisation, training, embeddings, baselines (no Kedro)."""

from ped_pipeline.encoder.baselines import (
    chunk_mean_fill,
    interpolation_fill,
    learning_check,
    masked_mse,
)
from ped_pipeline.encoder.embed import embed_chunks, embed_raw_chunks, reconstruct
from ped_pipeline.encoder.figures import training_curve
from ped_pipeline.encoder.fit import FittedEncoder, fit_encoder
from ped_pipeline.encoder.model import (
    SIZE_FIELDS,
    EncoderConfig,
    EncoderSettings,
    MaskedBatchNorm1d,
    TrajectoryEncoder,
)
from ped_pipeline.encoder.normalisation import Normaliser, fit_normaliser
from ped_pipeline.encoder.train import TrainConfig, TrainResult, TrainSettings, train_encoder

__all__ = [
    "SIZE_FIELDS",
    "EncoderConfig",
    "EncoderSettings",
    "FittedEncoder",
    "MaskedBatchNorm1d",
    "Normaliser",
    "TrainConfig",
    "TrainSettings",
    "TrainResult",
    "TrajectoryEncoder",
    "chunk_mean_fill",
    "embed_chunks",
    "embed_raw_chunks",
    "fit_encoder",
    "fit_normaliser",
    "interpolation_fill",
    "learning_check",
    "masked_mse",
    "reconstruct",
    "train_encoder",
    "training_curve",
]
