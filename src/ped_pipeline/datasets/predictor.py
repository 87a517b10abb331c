"""``PredictorDataset``: the catalog's handle on a run's predictor folder (``ped_pipeline.predict.bundle``).

Saves a :class:`~ped_pipeline.predict.bundle.PredictorBundle` as one folder (manifest with a
SHA-256 per file, written by :func:`~ped_pipeline.predict.bundle.write_bundle`) and loads it as a
ready :class:`~ped_pipeline.predict.Predictor`. One folder, so that kedro-mlflow can copy it as the
one artifact of the run's MLflow model (it copies each inference input's ``_filepath``).

Catalog::

    predictor:
      type: ped_pipeline.datasets.predictor.PredictorDataset
      filepath: data/07_model_output/predictor
"""

from __future__ import annotations

from pathlib import Path, PurePosixPath
from typing import Any

from kedro.io import AbstractDataset

from ped_pipeline.predict.bundle import MANIFEST, PredictorBundle, write_bundle


class PredictorDataset(AbstractDataset[PredictorBundle, Any]):
    """Writes a predictor bundle, reads a :class:`~ped_pipeline.predict.Predictor`."""

    def __init__(self, filepath: str, metadata: dict[str, Any] | None = None) -> None:
        self._filepath = PurePosixPath(Path(filepath).as_posix())
        self.metadata = metadata

    def load(self) -> Any:
        """The predictor, its process then settled for many requests (a served model loads
        once: :func:`~ped_pipeline.predict.process.settle_for_serving`)."""
        from ped_pipeline.predict.predictor import Predictor
        from ped_pipeline.predict.process import settle_for_serving

        predictor = Predictor.from_folder(Path(str(self._filepath)))
        settle_for_serving()
        return predictor

    def save(self, data: PredictorBundle) -> None:
        write_bundle(data, Path(str(self._filepath)))

    def _exists(self) -> bool:
        return (Path(str(self._filepath)) / MANIFEST).is_file()

    def _describe(self) -> dict[str, Any]:
        return {"filepath": str(self._filepath)}
