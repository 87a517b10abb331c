"""Input normalisation of chunk values, fitted on the training split only.

Two choices, both parameters: the position frame (``absolute`` map coordinates, or ``chunk_start``:
positions minus the chunk's row 0, docs/method.md §8) and the scaling (``standard``: per-feature mean and
standard deviation over the real steps of the training chunks; ``none``: raw units, the paper).
Padded steps stay 0 in every case. A hidden value is later zeroed in this normalised space, so with
``standard`` it is replaced by the training mean instead of by the point (0, 0) of the map.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated

import numpy as np
from pydantic import Field

from ped_pipeline.parameter_model import section
from ped_pipeline.trajectories import Standardiser

METHODS = ("standard", "none")
POSITION_FRAMES = ("absolute", "chunk_start")
POSITION_COLUMNS = (0, 1)  # x, y in FEATURES order


@section("train.normalisation")
class NormalisationSettings:
    """``train.normalisation``: how the encoder's inputs are normalised."""

    method: Annotated[
        str,
        Field(description=f"{METHODS}: per-feature z-score fitted on train, or raw units (paper)"),
    ] = "standard"
    position_frame: Annotated[
        str, Field(description=f"{POSITION_FRAMES}: positions as given or minus the chunk's row 0")
    ] = "absolute"

    def __post_init__(self) -> None:
        Normaliser(self.method, self.position_frame)  # the normaliser's own checks


@dataclass
class Normaliser:
    """Per-feature shift and scale applied after the frame change; ``to_dict`` is JSON-ready."""

    method: str = "standard"
    position_frame: str = "absolute"
    mean: list[float] = field(default_factory=list)
    std: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"normalisation.method={self.method!r}: expected one of {METHODS}")
        if self.position_frame not in POSITION_FRAMES:
            raise ValueError(
                f"normalisation.position_frame={self.position_frame!r}: "
                f"expected one of {POSITION_FRAMES}"
            )
        if len(self.mean) != len(self.std):
            raise ValueError(
                f"normaliser: {len(self.mean)} means but {len(self.std)} standard deviations"
            )

    def to_dict(self) -> dict:
        return {
            "method": self.method,
            "position_frame": self.position_frame,
            "mean": [float(v) for v in self.mean],
            "std": [float(v) for v in self.std],
        }

    @classmethod
    def from_dict(cls, data: dict) -> Normaliser:
        return cls(
            method=data["method"],
            position_frame=data["position_frame"],
            mean=list(data["mean"]),
            std=list(data["std"]),
        )

    def transform(self, values: np.ndarray, padding: np.ndarray) -> np.ndarray:
        """Normalised float32 copy of ``values`` (N, L, F); padded steps are 0."""
        framed = to_frame(values, padding, self.position_frame)
        if len(self.mean) != framed.shape[-1]:
            raise ValueError(
                f"normaliser was fitted on {len(self.mean)} features, "
                f"values have {framed.shape[-1]}"
            )
        scaled = self.standardiser.transform(framed)
        return np.where(padding[:, :, None], 0.0, scaled).astype(np.float32)

    @property
    def standardiser(self) -> Standardiser:
        """The z-score of this normalisation (``none``: mean 0, scale 1)."""
        columns = tuple(f"f{i}" for i in range(len(self.mean)))
        return Standardiser(columns, np.asarray(self.mean), np.asarray(self.std))


def to_frame(values: np.ndarray, padding: np.ndarray, position_frame: str) -> np.ndarray:
    """``values`` (N, L, F) in the requested position frame; padded steps 0."""
    values = np.asarray(values, dtype=np.float64)
    padding = np.asarray(padding, dtype=bool)
    if values.ndim != 3 or padding.shape != values.shape[:2]:
        raise ValueError(
            f"values must be (N, L, F) and padding (N, L); got {values.shape} and {padding.shape}"
        )
    if position_frame == "chunk_start":
        values = values.copy()
        cols = list(POSITION_COLUMNS)
        values[:, :, cols] -= values[:, :1, cols]  # row 0 of a chunk is always a real step
    elif position_frame != "absolute":
        raise ValueError(f"position_frame={position_frame!r}: expected one of {POSITION_FRAMES}")
    return np.where(padding[:, :, None], 0.0, values)


def fit_normaliser(
    values: np.ndarray,
    padding: np.ndarray,
    method: str = "standard",
    position_frame: str = "absolute",
) -> Normaliser:
    """Fit on the real (non-padded) steps of ``values`` (N, L, F); ``none`` stores mean 0, std 1.

    A feature with zero spread gets std 1 (it is only shifted).
    """
    framed = to_frame(values, padding, position_frame)
    real = framed[~np.asarray(padding, dtype=bool)]  # (n_real_steps, F)
    if len(real) == 0:
        raise ValueError(
            "fit_normaliser: no real (non-padded) step to fit on; is the training split empty?"
        )
    n_features = framed.shape[-1]
    if method == "none":
        mean, std = np.zeros(n_features), np.ones(n_features)
    elif method == "standard":
        fitted = Standardiser.fit(real, [f"f{i}" for i in range(n_features)], min_scale=1e-12)
        mean, std = fitted.mean, fitted.scale
    else:
        raise ValueError(f"normalisation.method={method!r}: expected one of {METHODS}")
    return Normaliser(
        method=method, position_frame=position_frame, mean=mean.tolist(), std=std.tolist()
    )
