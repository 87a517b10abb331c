"""A trained ``TrajectoryEncoder`` as a plain checkpoint ``{"config": dict, "state_dict": ...}``.

Plain types and tensors only, so ``torch.load(path, weights_only=True)`` reads it. Rebuilding the
model from the stored config loads the weights with strict key matching: missing or unexpected keys,
or weights whose shapes differ from the sizes in the config, raise a :class:`CheckpointError` that
names the file and every mismatch (never a silent partial load). The Kedro dataset
(:class:`~ped_pipeline.datasets.torch_model.TorchModelDataset`) and the predictor folder
(:mod:`ped_pipeline.predict.bundle`) both store the encoder this way.
"""

from __future__ import annotations

import io

import torch

from ped_pipeline.encoder.model import SIZE_FIELDS, EncoderConfig, TrajectoryEncoder


class CheckpointError(ValueError):
    """A checkpoint that is not an encoder's, or whose weights do not fit its config."""


def checkpoint(model: TrajectoryEncoder) -> dict:
    """The plain ``{"config", "state_dict"}`` dictionary that is saved."""
    return {
        "config": model.config.to_dict(),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
    }


def checkpoint_bytes(model: TrajectoryEncoder) -> bytes:
    """The file content of ``model``'s checkpoint."""
    buffer = io.BytesIO()
    torch.save(checkpoint(model), buffer)
    return buffer.getvalue()


def model_from_bytes(
    content: bytes, source: str, expected_config: dict | None = None
) -> TrajectoryEncoder:
    """The model of a checkpoint file's content; ``source`` names the file in every error."""
    data = torch.load(io.BytesIO(content), map_location="cpu", weights_only=True)
    return model_from_checkpoint(data, source, expected_config)


def model_from_checkpoint(
    data: dict, source: str, expected_config: dict | None = None
) -> TrajectoryEncoder:
    """Rebuild the model from a checkpoint; ``source`` names the file in every error."""
    if not isinstance(data, dict) or set(data) != {"config", "state_dict"}:
        keys = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise CheckpointError(
            f"{source}: expected a dict with 'config' and 'state_dict', got {keys}"
        )
    stored = data["config"]
    if expected_config:
        differing = {
            k: (stored.get(k), v)
            for k, v in expected_config.items()
            if k in SIZE_FIELDS and stored.get(k) != v
        }
        if differing:
            detail = ", ".join(
                f"{k}: file {a!r}, expected {b!r}" for k, (a, b) in differing.items()
            )
            raise CheckpointError(f"{source}: the model was saved with other sizes ({detail})")
    try:
        model = TrajectoryEncoder(EncoderConfig.from_params(stored))
    except (TypeError, ValueError) as error:
        raise CheckpointError(f"{source}: invalid model config {stored}: {error}") from error
    wanted = model.state_dict()
    given = data["state_dict"]
    missing = sorted(set(wanted) - set(given))
    unexpected = sorted(set(given) - set(wanted))
    shapes = [
        f"{k}: file {tuple(given[k].shape)}, model {tuple(wanted[k].shape)}"
        for k in wanted
        if k in given and tuple(given[k].shape) != tuple(wanted[k].shape)
    ]
    if missing or unexpected or shapes:
        parts = (
            ([f"missing keys {missing}"] if missing else [])
            + ([f"unexpected keys {unexpected}"] if unexpected else [])
            + ([f"mismatching sizes: {'; '.join(shapes)}"] if shapes else [])
        )
        raise CheckpointError(
            f"{source}: weights do not match the stored model config "
            f"{ {k: stored.get(k) for k in SIZE_FIELDS} } ({'; '.join(parts)})"
        )
    model.load_state_dict(given, strict=True)
    return model.eval()
