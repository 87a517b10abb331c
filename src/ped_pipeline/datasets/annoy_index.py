"""``AnnoyIndexDataset``: a ``ClusterIndex`` as an Annoy ``.ann`` file plus a JSON sidecar.

The sidecar (same path, suffix ``.json``) holds the metadata a query needs: dimension, metric,
n_trees, search_k, seed, k_nearest, the threshold and how it was set, and item → chunk_id and
cluster. Annoy memory-maps its file, so the path must be on the local filesystem. Both files are
written atomically, and the index carries a fit stamp (:mod:`ped_pipeline.datasets.stamps`) whose
``derived_from`` records the hash of the vectors it indexes (``derived_from: [embeddings file]``).

Catalog::

    raw_cluster_index:
      type: ped_pipeline.datasets.annoy_index.AnnoyIndexDataset
      filepath: data/06_models/raw_cluster_index.ann
      versioned: false   # optional; versions keep .ann and .json together in one folder
"""

from __future__ import annotations

from pathlib import Path, PurePosixPath
from typing import Any

from kedro.io.core import AbstractVersionedDataset, DatasetError, Version

from ped_pipeline.clustering.index import (
    ClusterIndex,
    IndexFileError,
    index_sidecar,
    read_index,
    write_index,
)
from ped_pipeline.datasets.atomic import replace_atomically
from ped_pipeline.datasets.stamps import FitStamped


class AnnoyIndexDataset(FitStamped, AbstractVersionedDataset[ClusterIndex, ClusterIndex]):
    """Saves and loads a :class:`~ped_pipeline.clustering.index.ClusterIndex`."""

    def __init__(
        self,
        filepath: str,
        prefault: bool = False,
        *,
        fitted_with: list[str] | None = None,
        derived_from: list[str] | None = None,
        version: Version | None = None,
        metadata: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(PurePosixPath(Path(filepath).as_posix()), version)
        self._prefault = prefault
        self._stamp_options(fitted_with, derived_from)
        self.metadata = metadata

    @staticmethod
    def _sidecar(path: PurePosixPath) -> Path:
        return index_sidecar(str(path))

    def load(self) -> ClusterIndex:
        path = self._get_load_path()
        sidecar = self._sidecar(path)
        if not Path(str(path)).is_file() or not sidecar.is_file():
            raise DatasetError(f"{self}: expected {path} and {sidecar}")
        self._check_stamp()
        try:
            return read_index(str(path), prefault=self._prefault)
        except IndexFileError as error:
            raise DatasetError(str(error)) from error

    def save(self, data: ClusterIndex) -> None:
        if not isinstance(data, ClusterIndex):
            raise DatasetError(f"{self}: expected a ClusterIndex, got {type(data).__name__}")
        path = Path(str(self._get_save_path()))
        # Annoy keeps its memory map of a loaded file: write to new names, then replace (the trees
        # first, then the sidecar).
        with (
            replace_atomically(self._sidecar(PurePosixPath(path.as_posix()))) as sidecar,
            replace_atomically(path) as trees,
        ):
            try:
                write_index(data, trees, sidecar, prefault=self._prefault)
            except OSError as error:
                raise DatasetError(f"{self}: {error}") from error
        self._write_stamp(path)

    def _exists(self) -> bool:
        try:
            path = self._get_load_path()
        except DatasetError:
            return False
        return Path(str(path)).is_file() and self._sidecar(path).is_file()

    def _describe(self) -> dict[str, Any]:
        return {
            "filepath": str(self._filepath),
            "prefault": self._prefault,
            "version": self._version,
        }
