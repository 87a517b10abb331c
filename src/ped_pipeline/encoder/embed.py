"""Inference with a trained encoder: chunk embeddings and reconstructions, deterministic.

The model runs in eval mode (no dropout, BatchNorm running statistics) without gradients, and
embeddings see unmasked inputs (docs/method.md §7, defect 2), so the same model and chunks give the same
embeddings on every run. On CPU the model's linear layers run as oneDNN's packed products
(:func:`inference_model`), wherever it embeds.
"""

from __future__ import annotations

import copy
from typing import Annotated

import numpy as np
import torch
from pydantic import Field
from torch import nn

from ped_pipeline.encoder.model import TrajectoryEncoder
from ped_pipeline.encoder.normalisation import Normaliser
from ped_pipeline.encoder.train import resolve_device, torch_settings
from ped_pipeline.parameter_model import section


@section("embed")
class EmbedSettings:
    """The ``embed:`` parameters: how every chunk is embedded with the trained encoder."""

    batch_size: Annotated[int, Field(ge=1, description="chunks per forward pass")] = 256
    device: Annotated[str, Field(description="auto: CUDA when present, else CPU")] = "auto"
    num_threads: Annotated[
        int | None, Field(description="torch CPU threads; null = torch's default")
    ] = None


# oneDNN's linear with its weight reordered once (what torch's inductor emits for CPU inference):
# the same values to float32 round-off, each row independent of the batch, ~2.4x the float32
# products of MKL's sgemm where MKL takes no AVX-512 path (measured on AMD EPYC; less on Intel).
# Absent in a torch built without oneDNN.
PACKED_LINEAR = torch.backends.mkldnn.is_available() and hasattr(
    torch.ops.mkldnn, "_linear_pointwise"
)


class PackedLinear(nn.Module):
    """An ``nn.Linear`` for float32 inference on CPU: oneDNN's product with the weight reordered
    when the layer is made (and again when it is copied or unpickled: the reordered weight is
    opaque, it has no storage to copy). Read-only: a changed weight is not reordered again."""

    def __init__(self, linear: nn.Linear) -> None:
        super().__init__()
        # the same storage as ``linear``'s, without gradients (its own flags left as they are)
        self.weight = nn.Parameter(linear.weight.detach(), requires_grad=False)
        self.bias = (
            None if linear.bias is None else nn.Parameter(linear.bias.detach(), requires_grad=False)
        )
        self._packed = torch.ops.mkldnn._reorder_linear_weight(self.weight)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.ops.mkldnn._linear_pointwise(x, self._packed, self.bias, "none", [], "")

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "_packed"}

    def __setstate__(self, state: dict) -> None:
        super().__setstate__(state)
        self._packed = torch.ops.mkldnn._reorder_linear_weight(self.weight)


def is_packed(model: TrajectoryEncoder) -> bool:
    """Whether ``model`` is an inference copy of :func:`inference_model` (its layers packed)."""
    return isinstance(model.output_layer, PackedLinear)


def inference_model(
    model: TrajectoryEncoder, device: torch.device | None = None
) -> TrajectoryEncoder:
    """The model as it embeds on ``device`` (default CPU): on CPU a copy with
    :class:`PackedLinear` layers, elsewhere the model itself; an inference copy is returned as it
    is (the caller's model is left as it is; the predictor makes its copy once, at load)."""
    on_cpu = device is None or device.type == "cpu"
    if is_packed(model):
        if not on_cpu:
            raise ValueError(f"a packed encoder runs on CPU only, not on {device}")
        return model
    if not (PACKED_LINEAR and on_cpu):
        return model
    twin = copy.deepcopy(model).cpu().eval()
    for parent in list(twin.modules()):
        for name, child in parent.named_children():
            if type(child) is nn.Linear:
                setattr(parent, name, PackedLinear(child))
    return twin


def _batches(
    model: TrajectoryEncoder,
    arrays: list[np.ndarray],
    compute,
    *,
    batch_size: int,
    device: str,
    num_threads: int | None,
) -> np.ndarray:
    if batch_size < 1:
        raise ValueError(f"batch_size={batch_size} must be >= 1")
    target = resolve_device(device)
    model = inference_model(model, target)
    n = len(arrays[0])
    outputs = []
    # moving a model walks all its parameters even when they are there already: a per-request
    # cost for the predictor's one chunk
    moved = next(model.parameters()).device != target
    with torch_settings(num_threads, True, target), torch.no_grad():
        model = model.to(target) if moved else model
        if model.training:  # eval() walks every module: a per-request cost once it is set
            model.eval()
        for start in range(0, n, batch_size):
            tensors = [
                torch.from_numpy(np.array(a[start : start + batch_size])).to(target)  # a copy
                for a in arrays
            ]
            outputs.append(compute(model, *tensors).float().cpu().numpy())
        if moved:
            model.cpu()
    return np.concatenate(outputs) if outputs else np.zeros((0,), dtype=np.float32)


def _check(model: TrajectoryEncoder, values: np.ndarray, padding: np.ndarray) -> None:
    config = model.config
    if values.ndim != 3 or values.shape[1:] != (config.max_len, config.n_features):
        raise ValueError(
            f"chunks have shape {values.shape[1:]} (steps, features); the model expects "
            f"({config.max_len}, {config.n_features})"
        )
    if padding.shape != values.shape[:2]:
        raise ValueError(f"padding shape {padding.shape} does not match values {values.shape}")
    if len(padding) and padding.all(axis=1).any():
        raise ValueError("a chunk has no real step: it cannot be embedded")


def embed_chunks(
    model: TrajectoryEncoder,
    values: np.ndarray,
    padding: np.ndarray,
    *,
    batch_size: int = 256,
    device: str = "cpu",
    num_threads: int | None = None,
) -> np.ndarray:
    """Embeddings (N, d_model) float32 of normalised chunks ``values`` (N, L, F): ReLU of the last
    encoder layer, mean over the non-padded steps."""
    values = np.asarray(values, dtype=np.float32)
    padding = np.asarray(padding, dtype=bool)
    _check(model, values, padding)
    if len(values) == 0:
        return np.zeros((0, model.config.d_model), dtype=np.float32)
    return _batches(
        model,
        [values, padding],
        lambda m, x, p: m.embed(x, p),
        batch_size=batch_size,
        device=device,
        num_threads=num_threads,
    )


def embed_raw_chunks(
    model: TrajectoryEncoder,
    normaliser: Normaliser,
    values: np.ndarray,
    padding: np.ndarray,
    *,
    batch_size: int = 256,
    device: str = "cpu",
    num_threads: int | None = None,
) -> np.ndarray:
    """Embeddings (N, d_model) of chunks in raw units (N, L, F): the encoder's normalisation, then
    :func:`embed_chunks`. The one path from a chunk to its transformer-space vector: the embed
    stage, the per-fold encoders of cross-validation and the query of an observed chunk."""
    return embed_chunks(
        model,
        normaliser.transform(values, padding),
        padding,
        batch_size=batch_size,
        device=device,
        num_threads=num_threads,
    )


def reconstruct(
    model: TrajectoryEncoder,
    values: np.ndarray,
    padding: np.ndarray,
    mask: np.ndarray,
    *,
    batch_size: int = 256,
    device: str = "cpu",
    num_threads: int | None = None,
) -> np.ndarray:
    """The model's reconstruction (N, L, F) of normalised ``values`` with ``mask`` values hidden."""
    values = np.asarray(values, dtype=np.float32)
    padding = np.asarray(padding, dtype=bool)
    _check(model, values, padding)
    if mask.shape != values.shape:
        raise ValueError(f"mask shape {mask.shape} does not match values {values.shape}")
    return _batches(
        model,
        [values, padding, np.asarray(mask, dtype=bool)],
        lambda m, x, p, k: m(x, p, k),
        batch_size=batch_size,
        device=device,
        num_threads=num_threads,
    )
