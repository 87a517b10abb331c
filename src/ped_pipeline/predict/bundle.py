"""What inference needs from a finished run, as one folder (docs/predict.md, "The model folder").

Written and read here with plain files, no Kedro (the catalog's ``predictor`` dataset,
:class:`~ped_pipeline.datasets.predictor.PredictorDataset`, calls :func:`write_bundle`). The folder
is the one artifact of the MLflow model (kedro-mlflow copies each inference input as one file or
folder) and what :meth:`Predictor.from_folder` reads::

    predictor/
      manifest.json                 format version, SHA-256 of every file below (integrity stamp)
      settings.json                 reachability, cluster, evaluation, embed, predict, ingest,
                                    chunking, context and calibration parameters, a_max
      encoder.pt, normalisation.json   the encoder and its input normalisation (optional)
      raw_standardiser.json         the raw space's standardiser (optional)
      raw_index.ann/.json, transformer_index.ann/.json   the cluster stage's indexes (optional)
      *.stamp.json                  fit stamps of encoder.pt and the .ann files (only in folders
                                    written before the manifest alone checked them; still read)
      history_chunks.parquet        every chunk of the history tracks (train + validation), labelled
      history_embeddings.parquet    their embeddings (optional)
      history_context.parquet       their context at t₀ (chunk_context's rows; optional: without
                                    it context_clusters serves the plain clusters)
      regions.json                  the intersections' regions
      calibration.parquet           the λ table (optional: without it, answers are uncalibrated)
      mondrian_calibration.parquet  λ per context group (optional: a run with calibration.mondrian)
      difficulty.pkl                the adaptive calibration's difficulty model for new
                                    pedestrians (optional: a run with calibration.adaptive)
      default_method.json           the run's default method: the smallest calibrated mean area at
                                    predict.level on its train + validation tracks, and the table
                                    it was chosen from (optional: older folders have none, and
                                    answer with transformer_clusters, flagged)
"""

from __future__ import annotations

import json
import pickle
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import pandas as pd

from ped_pipeline.clustering import ClusterIndex
from ped_pipeline.clustering.index import index_sidecar, read_index, write_index
from ped_pipeline.encoder import TrajectoryEncoder
from ped_pipeline.encoder.checkpoint import checkpoint_bytes, model_from_bytes
from ped_pipeline.evaluation.adaptive import DifficultyModel
from ped_pipeline.evaluation.calibration import PREDICTOR_FOLDS
from ped_pipeline.hashing import file_sha256

FORMAT_VERSION = 1
MANIFEST = "manifest.json"


class BundleError(ValueError):
    """A predictor folder that is incomplete, of another format, or altered since it was written."""


@dataclass
class PredictorBundle:
    """The products and parameters of a run that inference needs (see the module docstring).

    ``parameters``: ``{"reachability": ..., "cluster": ..., "evaluation": ..., "embed": ...,
    "predict": ..., "ingest": ..., "chunking": ..., "context": ..., "calibration": ...,
    "intersections": [...]}`` as the run had them;
    ``a_max``: the physics bound's acceleration as the run resolved it (``auto`` calibrated on the validation tracks);
    ``default_method``: ``{"method": name, "level": q, "table": [rows]}`` (the run's choice,
    ``predict.default_method.default_method_choice``), or None.
    """

    parameters: dict[str, Any]
    a_max: float
    history_chunks: pd.DataFrame
    regions: dict[str, Any]
    encoder: TrajectoryEncoder | None = None
    normalisation: dict | None = None
    raw_standardiser: dict | None = None
    raw_index: ClusterIndex | None = None
    transformer_index: ClusterIndex | None = None
    history_embeddings: pd.DataFrame | None = None
    calibration: pd.DataFrame | None = None
    default_method: dict[str, Any] | None = None
    mondrian_calibration: pd.DataFrame | None = None
    history_context: pd.DataFrame | None = None
    difficulty: DifficultyModel | None = None


def write_bundle(bundle: PredictorBundle, folder: str | Path) -> Path:
    """Write ``bundle`` into ``folder`` (replacing what a previous bundle left there)."""
    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    for old in root.iterdir():
        if old.is_file():
            old.unlink()
    settings = {"parameters": bundle.parameters, "a_max": float(bundle.a_max)}
    (root / "settings.json").write_text(json.dumps(settings, indent=1, default=list))
    (root / "regions.json").write_text(json.dumps(bundle.regions))
    bundle.history_chunks.to_parquet(root / "history_chunks.parquet", index=False)
    if bundle.encoder is not None:
        (root / "encoder.pt").write_bytes(checkpoint_bytes(bundle.encoder))
        (root / "normalisation.json").write_text(json.dumps(bundle.normalisation))
    if bundle.raw_standardiser is not None:
        (root / "raw_standardiser.json").write_text(json.dumps(bundle.raw_standardiser))
    for name, index in (("raw", bundle.raw_index), ("transformer", bundle.transformer_index)):
        if index is not None:
            trees = root / f"{name}_index.ann"
            write_index(index, trees, index_sidecar(trees))
    if bundle.history_embeddings is not None:
        bundle.history_embeddings.to_parquet(root / "history_embeddings.parquet", index=False)
    if bundle.history_context is not None:
        bundle.history_context.to_parquet(root / "history_context.parquet", index=False)
    if bundle.difficulty is not None:  # scikit-learn's trees: pickled, checked by the manifest
        (root / "difficulty.pkl").write_bytes(pickle.dumps(bundle.difficulty))
    if bundle.calibration is not None:
        bundle.calibration.to_parquet(root / "calibration.parquet", index=False)
    if bundle.mondrian_calibration is not None:
        bundle.mondrian_calibration.to_parquet(root / "mondrian_calibration.parquet", index=False)
    if bundle.default_method is not None:
        (root / "default_method.json").write_text(
            json.dumps(bundle.default_method, indent=1, default=_plain)
        )
    files = {p.name: file_sha256(p) for p in sorted(root.iterdir()) if p.name != MANIFEST}
    (root / MANIFEST).write_text(
        json.dumps({"format_version": FORMAT_VERSION, "files": files}, indent=1)
    )
    return root


def read_bundle(folder: str | Path) -> PredictorBundle:
    """Read a folder written by :func:`write_bundle`, checking its manifest first."""
    root = Path(folder)
    manifest_path = root / MANIFEST
    if not manifest_path.is_file():
        raise BundleError(f"{root}: no {MANIFEST}; not a predictor folder (docs/predict.md)")
    manifest = json.loads(manifest_path.read_text())
    if manifest.get("format_version") != FORMAT_VERSION:
        raise BundleError(
            f"{manifest_path}: format_version {manifest.get('format_version')!r}, this code "
            f"reads {FORMAT_VERSION}: rerun the training run with this version"
        )
    for name, digest in manifest["files"].items():
        path = root / name
        if not path.is_file() or file_sha256(path) != digest:
            raise BundleError(f"{path}: missing or changed since the run wrote it")
    settings = json.loads((root / "settings.json").read_text())

    def optional(name: str, read):
        return read(root / name) if name in manifest["files"] else None

    return PredictorBundle(
        parameters=settings["parameters"],
        a_max=float(settings["a_max"]),
        history_chunks=pd.read_parquet(root / "history_chunks.parquet"),
        regions=json.loads((root / "regions.json").read_text()),
        encoder=optional("encoder.pt", lambda p: model_from_bytes(p.read_bytes(), str(p))),
        normalisation=optional("normalisation.json", lambda p: json.loads(p.read_text())),
        raw_standardiser=optional("raw_standardiser.json", lambda p: json.loads(p.read_text())),
        raw_index=optional("raw_index.ann", read_index),
        transformer_index=optional("transformer_index.ann", read_index),
        history_embeddings=optional("history_embeddings.parquet", pd.read_parquet),
        calibration=optional("calibration.parquet", pd.read_parquet),
        default_method=optional("default_method.json", lambda p: json.loads(p.read_text())),
        mondrian_calibration=optional("mondrian_calibration.parquet", pd.read_parquet),
        history_context=optional("history_context.parquet", pd.read_parquet),
        difficulty=optional("difficulty.pkl", lambda p: pickle.loads(p.read_bytes())),  # noqa: S301 (checked against the manifest)
    )


def _plain(value: Any) -> Any:
    """numpy scalars as Python numbers (the choice table's cells)."""
    return value.item() if hasattr(value, "item") else str(value)


def assemble_bundle(  # noqa: PLR0913 (one argument per product of the run)
    *,
    chunks: pd.DataFrame,
    track_split: pd.DataFrame,
    chunk_labels: pd.DataFrame,
    instances: pd.DataFrame,
    regions: dict[str, Any],
    parameters: dict[str, Any],
    embeddings: pd.DataFrame | None = None,
    raw_standardiser: dict | None = None,
    raw_index: ClusterIndex | None = None,
    transformer_index: ClusterIndex | None = None,
    encoder: TrajectoryEncoder | None = None,
    normalisation: dict | None = None,
    calibration: pd.DataFrame | None = None,
    default_method: dict[str, Any] | None = None,
    mondrian_calibration: pd.DataFrame | None = None,
    chunk_context: pd.DataFrame | None = None,
    difficulty: DifficultyModel | None = None,
) -> PredictorBundle:
    """The bundle of a run: the history of its evaluation without cross-validation (train +
    validation tracks, ``engine.plan_folds``), labelled; the physics a_max resolved as the
    evaluation resolves it (``auto``: on the validation tracks); the products as they are.
    ``calibration``: the run's λ table; its ``fold: all`` rows (from every out-of-fold gauge of a
    cross-validation) or, without CV, its ``fold: validation`` rows (split conformal on the
    validation tracks) are kept; an empty table leaves the bundle uncalibrated.
    ``default_method``: the run's choice (``predict.default_method``), kept as it is.
    ``mondrian_calibration``: the run's λ per context group; its rows of the folds kept from the
    λ table are kept (none: the predictor answers with the pooled λ). ``chunk_context``: the
    run's context per chunk; the history chunks' rows are kept (``context_clusters``' groups).
    ``difficulty``: the adaptive calibration's model for new pedestrians, kept as it is."""
    from ped_pipeline.selection.engine import plan_folds, resolve_a_max
    from ped_pipeline.selection.settings import ReachabilityConfig

    config = ReachabilityConfig.from_params(parameters["reachability"])
    # One fold, no cross-validation: a leave-one-place-out run (cv_by: intersection) too.
    single = replace(config.selection, cv_folds=None, cv_by="track", intersections=None)
    _, plan = plan_folds(instances.iloc[:0], track_split, single)
    history_tracks, calibration_tracks = plan[0]
    history = chunks[chunks["track_id"].isin(history_tracks)]
    labels = chunk_labels.drop_duplicates("chunk_id").set_index("chunk_id")["label"]
    history = history.assign(label=history["chunk_id"].map(labels).fillna("unlabeled"))
    if embeddings is not None:
        embeddings = embeddings[embeddings["chunk_id"].isin(history["chunk_id"])]
    if chunk_context is not None:
        chunk_context = chunk_context[chunk_context["chunk_id"].isin(history["chunk_id"])]
        chunk_context = chunk_context.reset_index(drop=True)
    calibration, mondrian_calibration = (
        None if table is None else _predictor_folds(table)
        for table in (calibration, mondrian_calibration)
    )
    return PredictorBundle(
        parameters=parameters,
        a_max=resolve_a_max(single, instances, calibration_tracks, config.options),
        history_chunks=history.reset_index(drop=True),
        regions=regions,
        encoder=encoder,
        normalisation=normalisation,
        raw_standardiser=raw_standardiser,
        raw_index=raw_index,
        transformer_index=transformer_index,
        history_embeddings=None if embeddings is None else embeddings.reset_index(drop=True),
        calibration=calibration,
        default_method=default_method,
        mondrian_calibration=mondrian_calibration,
        history_context=chunk_context,
        difficulty=difficulty,
    )


def _predictor_folds(table: pd.DataFrame) -> pd.DataFrame | None:
    """The rows of a λ table a predictor applies (:data:`PREDICTOR_FOLDS`), None if it has none."""
    if "fold" not in table.columns:
        return None
    kept = table[table["fold"].astype(str).isin(PREDICTOR_FOLDS)]
    return kept.reset_index(drop=True) if len(kept) else None
