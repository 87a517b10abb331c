"""A trained ``TrajectoryEncoder`` as one versioned file: ``{"config": dict, "state_dict": ...}``.

The file holds only plain types and tensors, so ``torch.load(path, weights_only=True)`` reads it.
Loading rebuilds the model from the stored config and loads the weights with strict key matching
(:mod:`ped_pipeline.encoder.checkpoint`): missing or unexpected keys, or weights whose shapes differ
from the sizes in the config, raise a ``DatasetError`` that names the file and every mismatch (never
a silent partial load). Passing ``expected_config`` (sizes the caller needs, e.g.
``{"d_model": 128}``) also rejects a file whose stored sizes differ. The file is written atomically
and carries a fit stamp (:mod:`ped_pipeline.datasets.stamps`: ``fitted_with`` names its
normalisation).
"""

from __future__ import annotations

from copy import deepcopy
from pathlib import PurePosixPath
from typing import Any

import fsspec
from kedro.io.core import (
    AbstractVersionedDataset,
    DatasetError,
    Version,
    get_filepath_str,
    get_protocol_and_path,
)

from ped_pipeline.datasets.atomic import replace_atomically
from ped_pipeline.datasets.stamps import FitStamped
from ped_pipeline.encoder.checkpoint import (  # checkpoint: the saved dictionary, for tests too
    CheckpointError,
    checkpoint,
    checkpoint_bytes,
    model_from_bytes,
)
from ped_pipeline.encoder.model import TrajectoryEncoder

__all__ = ["TorchModelDataset", "checkpoint"]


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
            content = file.read()
        try:
            return model_from_bytes(content, path, self._expected_config)
        except CheckpointError as error:
            raise DatasetError(str(error)) from error

    def save(self, data: TrajectoryEncoder) -> None:
        if not isinstance(data, TrajectoryEncoder):
            raise DatasetError(
                f"TorchModelDataset saves a TrajectoryEncoder, got {type(data).__name__}"
            )
        path = get_filepath_str(self._get_save_path(), self._protocol)
        content = checkpoint_bytes(data)
        if self._protocol == "file":
            with replace_atomically(path) as temporary:
                temporary.write_bytes(content)
            self._write_stamp(path)
        else:
            with self._fs.open(path, mode="wb") as file:
                file.write(content)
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
