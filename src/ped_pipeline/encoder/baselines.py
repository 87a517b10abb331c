"""Model-free fills of hidden values, to judge whether the encoder learned anything.

``interpolation_fill``: each hidden value is linearly interpolated between the nearest shown real
values of the same feature before and after it (a run hidden at a chunk's start or end takes the
nearest shown value). ``chunk_mean_fill``: each hidden value is the mean of the shown real values
of its feature in its chunk. A feature with nothing shown in a chunk falls back to 0 (the training
mean in standardised units). All arrays are (N, L, F); masks are True where hidden; vectorised.
"""

from __future__ import annotations

import numpy as np


def _shown(mask: np.ndarray, padding: np.ndarray) -> np.ndarray:
    return ~mask & ~padding[:, :, None]


def interpolation_fill(values: np.ndarray, padding: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``values`` with every hidden value replaced by linear interpolation across its hidden run."""
    values = np.asarray(values, dtype=np.float64)
    shown = _shown(mask, padding)
    length = values.shape[1]
    step = np.arange(length)[None, :, None]  # (1, L, 1)
    # index of the last shown step at or before t, and of the first shown step at or after t
    before = np.maximum.accumulate(np.where(shown, step, -1), axis=1)
    after = np.flip(
        np.minimum.accumulate(np.flip(np.where(shown, step, length), axis=1), axis=1), axis=1
    )
    has_before, has_after = before >= 0, after < length
    v_before = np.take_along_axis(values, np.clip(before, 0, length - 1), axis=1)
    v_after = np.take_along_axis(values, np.clip(after, 0, length - 1), axis=1)
    both = has_before & has_after
    weight = np.where(both, (step - before) / np.maximum(after - before, 1), 0.0)
    filled = np.where(
        both,
        v_before + weight * (v_after - v_before),
        np.where(has_before, v_before, np.where(has_after, v_after, 0.0)),
    )
    return np.where(mask, filled, values)


def chunk_mean_fill(values: np.ndarray, padding: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``values`` with every hidden value replaced by its chunk's mean of the shown values."""
    values = np.asarray(values, dtype=np.float64)
    shown = _shown(mask, padding)
    count = shown.sum(axis=1, keepdims=True)  # (N, 1, F)
    mean = np.where(
        count > 0, (values * shown).sum(axis=1, keepdims=True) / np.maximum(count, 1), 0.0
    )
    return np.where(mask, mean, values)


def masked_mse(
    prediction: np.ndarray, target: np.ndarray, mask: np.ndarray, padding: np.ndarray
) -> tuple[float, list[float]]:
    """Mean squared error over hidden real values: overall and per feature (NaN if none hidden)."""
    hidden = mask & ~padding[:, :, None]
    error = np.where(hidden, (np.asarray(prediction, dtype=np.float64) - target) ** 2, 0.0)
    count = hidden.sum(axis=(0, 1))
    per_feature = np.where(count > 0, error.sum(axis=(0, 1)) / np.maximum(count, 1), np.nan)
    overall = float(error.sum() / hidden.sum()) if hidden.any() else float("nan")
    return overall, [float(v) for v in per_feature]


def learning_check(
    prediction: np.ndarray,
    values: np.ndarray,
    padding: np.ndarray,
    mask: np.ndarray,
    features: tuple[str, ...] | None = None,
) -> dict:
    """Masked-value MSE of the model, of linear interpolation and of the chunk mean, on the same
    hidden values (overall and per feature), and whether the model beats each baseline.

    Scored are the hidden values whose chunk shows at least one value of the same feature: where
    every real value of a feature is hidden (a short chunk masked whole), neither baseline is
    defined and any fill is a guess. Their count is reported as ``unscored_values``."""
    features = features or tuple(f"f{i}" for i in range(values.shape[-1]))
    fills = {
        "model": prediction,
        "interpolation": interpolation_fill(values, padding, mask),
        "chunk_mean": chunk_mean_fill(values, padding, mask),
    }
    hidden = mask & ~padding[:, :, None]
    something_shown = _shown(mask, padding).any(axis=1, keepdims=True)  # (N, 1, F)
    scored = hidden & something_shown
    report: dict = {
        "hidden_values": int(hidden.sum()),
        "scored_values": int(scored.sum()),
        "unscored_values": int((hidden & ~something_shown).sum()),
        "chunks": int(len(values)),
    }
    for name, fill in fills.items():
        overall, per_feature = masked_mse(fill, values, scored, padding)
        report[f"{name}_mse"] = overall
        report[f"{name}_mse_per_feature"] = dict(zip(features, per_feature, strict=True))
    report["model_beats_interpolation"] = bool(report["model_mse"] < report["interpolation_mse"])
    report["model_beats_chunk_mean"] = bool(report["model_mse"] < report["chunk_mean_mse"])
    return report
