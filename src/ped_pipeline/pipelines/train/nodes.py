"""Nodes of the train pipeline: thin adapters of ``ped_pipeline.masking`` and ``ped_pipeline.encoder``.

Chunk sets travel between nodes as ``{"chunk_id": (N,), "values": (N, L, 6), "padding": (N, L)}``
(raw units; each node normalises with the fitted ``encoder_normalisation``).
"""

from __future__ import annotations

import logging

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from ped_pipeline.encoder import (
    EncoderConfig,
    Normaliser,
    TrajectoryEncoder,
    fit_encoder,
    learning_check,
    reconstruct,
    training_curve,
)
from ped_pipeline.trajectories import FEATURES, chunk_tensor, track_of

logger = logging.getLogger(__name__)


def split_chunks(chunks: pd.DataFrame, track_split: pd.DataFrame, model: dict) -> tuple[dict, dict]:
    """chunks + track_split → the train and validation chunk sets (test chunks are left out).

    Raises a ``ValueError`` when a split is empty, or when ``model.max_len`` (a deprecated alias:
    the encoder's length is the chunks', ``chunking.chunk_length``) is set and differs.
    """
    missing = sorted(
        {"chunk_id", "track_id", "step", "is_padding", *FEATURES} - set(chunks.columns)
    )
    if missing:
        raise ValueError(f"chunks lacks column(s) {missing}")
    ids, values, padding = chunk_tensor(chunks)
    max_len = EncoderConfig.from_params(model).max_len
    if "max_len" in model and values.shape[1] != max_len:
        raise ValueError(
            f"chunks have {values.shape[1]} steps, the encoder expects model.max_len={max_len}"
        )
    split = track_split.set_index("track_id")["split"].reindex(track_of(ids)).to_numpy()
    sets = {}
    for name in ("train", "validation"):
        keep = split == name
        if not keep.any():
            raise ValueError(
                f"the {name} split holds no chunk ({len(ids)} chunks, split counts "
                f"{pd.Series(split).value_counts(dropna=False).to_dict()})"
            )
        sets[name] = {"chunk_id": ids[keep], "values": values[keep], "padding": padding[keep]}
    logger.info(
        "encoder chunks: %d train, %d validation",
        len(sets["train"]["chunk_id"]),
        len(sets["validation"]["chunk_id"]),
    )
    return sets["train"], sets["validation"]


def train_model(
    train_chunks: dict, validation_chunks: dict, parameters: dict
) -> tuple[np.ndarray, list[dict], dict, TrajectoryEncoder, dict, dict]:
    """Fit the encoder (``encoder.fit_encoder``: normalisation, masks, training); returns the
    validation masks (S, N, L, F), the hardening schedule, the normalisation as a dict, the best
    model, the training history and the loss histories (``train_loss``, ``validation_loss`` per
    epoch) as MLflow metrics."""
    fitted = fit_encoder(
        train_chunks["values"],
        train_chunks["padding"],
        validation_chunks["values"],
        validation_chunks["padding"],
        parameters,
    )
    result = fitted.result
    seconds = sum(h["seconds"] for h in result.history)
    n_chunks = len(train_chunks["chunk_id"]) + len(validation_chunks["chunk_id"])
    history = {
        "epochs": result.history,
        "best_epoch": result.best_epoch,
        "best_validation_loss": result.best_validation_loss,
        "stopped_early": result.stopped_early,
        "n_parameters": result.model.n_parameters(),
        "train_chunks": len(train_chunks["chunk_id"]),
        "validation_chunks": len(validation_chunks["chunk_id"]),
        "seconds": seconds,
        "chunks_per_second": n_chunks * len(result.history) / seconds if seconds else None,
        "loss": parameters["loss"],
        "model": result.model.config.to_dict(),
    }
    metrics = {
        "train_loss": [{"value": h["train_loss"], "step": h["epoch"]} for h in result.history],
        "validation_loss": [
            {"value": h["validation_loss"], "step": h["epoch"]} for h in result.history
        ],
        "best_epoch": {"value": float(result.best_epoch), "step": 0},
        "best_validation_loss": {"value": float(result.best_validation_loss), "step": 0},
        "epochs_trained": {"value": float(len(result.history)), "step": 0},
        "n_parameters": {"value": float(history["n_parameters"]), "step": 0},
    }
    return (
        fitted.validation_masks,
        fitted.schedule,
        fitted.normaliser.to_dict(),
        result.model,
        history,
        metrics,
    )


def _normalised(chunk_set: dict, normalisation: dict) -> np.ndarray:
    return Normaliser.from_dict(normalisation).transform(chunk_set["values"], chunk_set["padding"])


def check_learning(
    model: TrajectoryEncoder,
    validation_chunks: dict,
    validation_masks: np.ndarray,
    normalisation: dict,
    parameters: dict,
) -> tuple[dict, dict]:
    """Masked-value MSE on the validation chunks (first-stage masks) of the model, of linear
    interpolation and of the chunk mean, in normalised units; the report adds raw units per feature."""
    values = _normalised(validation_chunks, normalisation)
    padding, mask = validation_chunks["padding"], validation_masks[0]
    prediction = reconstruct(
        model,
        values,
        padding,
        mask,
        batch_size=int(parameters["batch_size"]),
        device=parameters["device"],
        num_threads=parameters["num_threads"],
    )
    report = learning_check(prediction, values, padding, mask, FEATURES)
    std = dict(zip(FEATURES, Normaliser.from_dict(normalisation).std, strict=True))
    for name in ("model", "interpolation", "chunk_mean"):
        report[f"{name}_mse_per_feature_raw_units"] = {
            f: v * std[f] ** 2 for f, v in report[f"{name}_mse_per_feature"].items()
        }
    report["units"] = "normalised" if normalisation["method"] != "none" else "raw"
    logger.info(
        "learning check (masked-value MSE over %d of %d hidden values): model %.4g, "
        "interpolation %.4g, chunk mean %.4g",
        report["scored_values"],
        report["hidden_values"],
        report["model_mse"],
        report["interpolation_mse"],
        report["chunk_mean_mse"],
    )
    metrics = {
        k: {"value": float(report[k]), "step": 0}
        for k in ("model_mse", "interpolation_mse", "chunk_mean_mse")
    }
    metrics["model_over_interpolation"] = {
        "value": float(report["model_mse"] / report["interpolation_mse"])
        if report["interpolation_mse"]
        else float("nan"),
        "step": 0,
    }
    return report, metrics


def plot_training_curve(training_history: dict) -> Figure:
    """Train and validation loss per epoch, best epoch marked (``encoder.training_curve``)."""
    return training_curve(training_history)
