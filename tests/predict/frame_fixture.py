"""A predictor of the SinD sample built in this process from the core (no Kedro run): the raw
space of the cluster stage, a small untrained encoder with its transformer space, the regions and
the λ table made up for the test (tests/predict/test_frame.py; benchmarks/bench_frame.py builds a
real run instead)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import torch

from ped_pipeline.clustering import chunk_history, fit_raw_space
from ped_pipeline.clustering.space import fit_table_space
from ped_pipeline.encoder import TrajectoryEncoder, embed_raw_chunks
from ped_pipeline.encoder.model import EncoderSettings
from ped_pipeline.encoder.normalisation import fit_normaliser
from ped_pipeline.evaluation.adaptive import ADAPTIVE_SUFFIX, DifficultyModel
from ped_pipeline.predict.bundle import assemble_bundle
from ped_pipeline.predict.predictor import Predictor
from ped_pipeline.selection.instances import build_instances
from ped_pipeline.selection.oracle import label_chunks
from ped_pipeline.selection.regions import intersection_regions
from ped_pipeline.trajectories import chunk_tensor

ROOT = Path(__file__).resolve().parents[2]
METHODS = (
    "baseline",
    "labeling",
    "all_history",
    "raw_clusters",
    "transformer_clusters",
    "context_clusters",
    "learned_centre",
)


def sind_predictor(
    sind: SimpleNamespace,
    params: dict,
    raw_root: Path,
    chunk_context: pd.DataFrame | None = None,
    difficulty: DifficultyModel | None = None,
) -> Predictor:
    """The predictor of ``sind`` (``data_processing_in_process`` of the sample) with the run's
    ``params`` (``project_parameters("sind", ...)``), every method answering, calibrated at 0.9
    with made-up λ_k = 1 + k/48 for every method; ``chunk_context``: the chunks' context (for
    ``context_clusters``' groups; None: every history chunk's context unknown); ``difficulty``:
    an adaptive calibration's model (every method then also as ``<method>_adaptive``, its λ_k
    = 2 + k/48)."""
    chunks, split = sind.chunks, sind.track_split
    history = chunk_history(chunks, split)
    _, raw = fit_raw_space(chunks, history, params["cluster"])
    ids, values, padding = chunk_tensor(chunks)
    torch.manual_seed(0)
    encoder = TrajectoryEncoder(
        EncoderSettings(d_model=16, n_heads=2, n_layers=1, d_ff=32, dropout=0.0)
    ).eval()
    normaliser = fit_normaliser(values, padding, "standard", "chunk_start")
    vectors = embed_raw_chunks(encoder, normaliser, values, padding, num_threads=1)
    embeddings = pd.DataFrame(vectors, columns=[f"e{i}" for i in range(vectors.shape[1])])
    embeddings.insert(0, "chunk_id", ids)
    transformer = fit_table_space(embeddings, history, params["cluster"], "embeddings")
    regions = intersection_regions(params["intersections"], raw_root, ROOT)
    steps = np.arange(1, 49)
    calibration = pd.concat(
        pd.DataFrame({"method": m, "level": 0.9, "step": steps, "fold": "all", "n": 100,
                      "rank": 91, "lambda": 1.0 + steps / 48})
        for m in (*METHODS, "physics")
    )  # fmt: skip
    if difficulty is not None:
        adaptive = calibration.assign(
            method=calibration["method"] + ADAPTIVE_SUFFIX,
            **{"lambda": 2.0 + calibration["step"] / 48},
        )
        calibration = pd.concat([calibration, adaptive], ignore_index=True)
    parameters = {
        "reachability": params["reachability"],
        "cluster": params["cluster"],
        "evaluation": params["evaluation"],
        "embed": params["embed"],
        "predict": {**params["predict"], "level": 0.9},
        "ingest": params["ingest"],
        "intersections": sorted(params["intersections"]),
    }
    bundle = assemble_bundle(
        chunks=chunks,
        track_split=split,
        chunk_labels=label_chunks(chunks, regions),
        instances=build_instances(sind.tracks, None),
        regions=regions,
        parameters=parameters,
        embeddings=embeddings,
        raw_standardiser=raw.standardiser.to_dict(),
        raw_index=raw.index,
        transformer_index=transformer.index,
        encoder=encoder,
        normalisation=normaliser.to_dict(),
        calibration=calibration,
        difficulty=difficulty,
        chunk_context=chunk_context,
    )
    return Predictor.from_bundle(bundle)
