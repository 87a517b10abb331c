"""``AnnoyIndexDataset``: a ``ClusterIndex`` as an Annoy ``.ann`` file plus a JSON sidecar.

The sidecar (same path, suffix ``.json``) holds the metadata a query needs: dimension, metric,
n_trees, search_k, seed, k_nearest, the threshold and how it was set, and item → chunk_id and
cluster. Annoy memory-maps its file, so the path must be on the local filesystem.

Catalog::

    raw_cluster_index:
      type: ped_pipeline.datasets.annoy_index.AnnoyIndexDataset
      filepath: data/06_models/raw_cluster_index.ann
      versioned: false   # optional; versions keep .ann and .json together in one folder
"""

from __future__ import annotations

import json
from pathlib import Path, PurePosixPath
from typing import Any

from annoy import AnnoyIndex
from kedro.io.core import AbstractVersionedDataset, DatasetError, Version

from ped_pipeline.clustering.index import ClusterIndex

FORMAT_VERSION = 1


class AnnoyIndexDataset(AbstractVersionedDataset[ClusterIndex, ClusterIndex]):
    """Saves and loads a :class:`~ped_pipeline.clustering.index.ClusterIndex`."""

    def __init__(
        self,
        filepath: str,
        prefault: bool = False,
        version: Version | None = None,
        metadata: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(PurePosixPath(Path(filepath).as_posix()), version)
        self._prefault = prefault
        self.metadata = metadata

    @staticmethod
    def _sidecar(path: PurePosixPath) -> Path:
        return Path(str(path)).with_suffix(".json")

    def load(self) -> ClusterIndex:
        path = self._get_load_path()
        sidecar = self._sidecar(path)
        if not Path(str(path)).is_file() or not sidecar.is_file():
            raise DatasetError(f"{self}: expected {path} and {sidecar}")
        meta = json.loads(sidecar.read_text())
        if meta.get("format_version") != FORMAT_VERSION:
            raise DatasetError(
                f"{sidecar}: format_version {meta.get('format_version')!r}, "
                f"this code reads {FORMAT_VERSION}"
            )
        annoy = AnnoyIndex(int(meta["dimension"]), meta["metric"])
        annoy.load(str(path), prefault=self._prefault)
        try:
            return ClusterIndex.from_metadata(annoy, meta)
        except ValueError as err:
            raise DatasetError(f"{self}: {err}") from err

    def save(self, data: ClusterIndex) -> None:
        if not isinstance(data, ClusterIndex):
            raise DatasetError(f"{self}: expected a ClusterIndex, got {type(data).__name__}")
        path = Path(str(self._get_save_path()))
        path.parent.mkdir(parents=True, exist_ok=True)
        # Annoy keeps its memory map of a loaded file: write to a new name, then replace.
        tmp = path.with_suffix(".ann.tmp")
        if not data.annoy.save(str(tmp), prefault=self._prefault):
            raise DatasetError(f"{self}: Annoy could not write {tmp}")
        tmp.replace(path)
        meta = {"format_version": FORMAT_VERSION, **data.metadata()}
        self._sidecar(PurePosixPath(path.as_posix())).write_text(json.dumps(meta, indent=1))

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
