"""A trained ``TrajectoryEncoder`` as one versioned file: ``{"config": dict, "state_dict": ...}``.

The file holds only plain types and tensors, so ``torch.load(path, weights_only=True)`` reads it.
Loading rebuilds the model from the stored config and loads the weights with strict key matching:
missing or unexpected keys, or weights whose shapes differ from the sizes in the config, raise a
``DatasetError`` that names the file and every mismatch (never a silent partial load). Passing
``expected_config`` (sizes the caller needs, e.g. ``{"d_model": 128}``) also rejects a file whose
stored sizes differ. The file is written atomically and carries a fit stamp
(:mod:`ped_pipeline.datasets.stamps`: ``fitted_with`` names its normalisation).
"""

from __future__ import annotations

import io
from copy import deepcopy
from pathlib import PurePosixPath
from typing import Any

import fsspec
import torch
from kedro.io.core import (
    AbstractVersionedDataset,
    DatasetError,
    Version,
    get_filepath_str,
    get_protocol_and_path,
)

from ped_pipeline.datasets.atomic import replace_atomically
from ped_pipeline.datasets.stamps import FitStamped
from ped_pipeline.encoder.model import SIZE_FIELDS, EncoderConfig, TrajectoryEncoder


def checkpoint(model: TrajectoryEncoder) -> dict:
    """The plain ``{"config", "state_dict"}`` dictionary that is saved."""
    return {
        "config": model.config.to_dict(),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
    }


def model_from_checkpoint(
    data: dict, source: str, expected_config: dict | None = None
) -> TrajectoryEncoder:
    """Rebuild the model from a checkpoint; ``source`` names the file in every error."""
    if not isinstance(data, dict) or set(data) != {"config", "state_dict"}:
        keys = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise DatasetError(f"{source}: expected a dict with 'config' and 'state_dict', got {keys}")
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
            raise DatasetError(f"{source}: the model was saved with other sizes ({detail})")
    try:
        model = TrajectoryEncoder(EncoderConfig.from_params(stored))
    except (TypeError, ValueError) as error:
        raise DatasetError(f"{source}: invalid model config {stored}: {error}") from error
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
        raise DatasetError(
            f"{source}: weights do not match the stored model config "
            f"{ {k: stored.get(k) for k in SIZE_FIELDS} } ({'; '.join(parts)})"
        )
    model.load_state_dict(given, strict=True)
    return model.eval()


class TorchModelDataset(FitStamped, AbstractVersionedDataset[TrajectoryEncoder, TrajectoryEncoder]):
    """Saves and loads a ``TrajectoryEncoder`` (config + state_dict in one ``torch.save`` file).

    Example (catalog.yml)::

        encoder_model:
          type: ped_pipeline.datasets.torch_model.TorchModelDataset
          filepath: data/06_models/encoder_model.pt
          versioned: true
    """

    def __init__(
        self,
        *,
        filepath: str,
        expected_config: dict | None = None,
        fitted_with: list[str] | None = None,
        derived_from: list[str] | None = None,
        version: Version | None = None,
        credentials: dict[str, Any] | None = None,
        fs_args: dict[str, Any] | None = None,
        metadata: dict[str, Any] | None = None,
    ) -> None:
        protocol, path = get_protocol_and_path(filepath, version)
        self._protocol = protocol
        fs_args = deepcopy(fs_args) or {}
        if protocol == "file":
            fs_args.setdefault("auto_mkdir", True)
        self._fs = fsspec.filesystem(protocol, **(deepcopy(credentials) or {}), **fs_args)
        self._expected_config = dict(expected_config or {})
        self._stamp_options(fitted_with, derived_from)
        self.metadata = metadata
        super().__init__(
            filepath=PurePosixPath(path),
            version=version,
            exists_function=self._fs.exists,
            glob_function=self._fs.glob,
        )

    def load(self) -> TrajectoryEncoder:
        path = get_filepath_str(self._get_load_path(), self._protocol)
        if self._protocol == "file":
            self._check_stamp()
        with self._fs.open(path, mode="rb") as file:
            data = torch.load(io.BytesIO(file.read()), map_location="cpu", weights_only=True)
        return model_from_checkpoint(data, path, self._expected_config)

    def save(self, data: TrajectoryEncoder) -> None:
        if not isinstance(data, TrajectoryEncoder):
            raise DatasetError(
                f"TorchModelDataset saves a TrajectoryEncoder, got {type(data).__name__}"
            )
        path = get_filepath_str(self._get_save_path(), self._protocol)
        buffer = io.BytesIO()
        torch.save(checkpoint(data), buffer)
        if self._protocol == "file":
            with replace_atomically(path) as temporary:
                temporary.write_bytes(buffer.getvalue())
            self._write_stamp(path)
        else:
            with self._fs.open(path, mode="wb") as file:
                file.write(buffer.getvalue())
        self._fs.invalidate_cache(get_filepath_str(self._filepath, self._protocol))

    def _exists(self) -> bool:
        try:
            path = get_filepath_str(self._get_load_path(), self._protocol)
        except DatasetError:
            return False
        return self._fs.exists(path)

    def _release(self) -> None:
        super()._release()
        self._fs.invalidate_cache(get_filepath_str(self._filepath, self._protocol))

    def _describe(self) -> dict[str, Any]:
        return {
            "filepath": self._filepath,
            "protocol": self._protocol,
            "version": self._version,
            "expected_config": self._expected_config,
        }
