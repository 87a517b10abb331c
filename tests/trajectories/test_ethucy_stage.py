"""The ``ethucy`` environment's parameters end to end, in this process: synthetic files in ETH/UCY's
raw format → data_processing's core → the reachability stage (SequentialRunner, in-memory catalog)
with leave-one-scene-out. A ``kedro run --env=ethucy`` needs the encoder and cluster stages first,
minutes on a shared machine, so it is not part of the tests (docs/ethucy.md gives the command)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import ETHUCY_FILES, project_parameters
from kedro.io import DataCatalog, MemoryDataset
from kedro.runner import SequentialRunner

from ped_pipeline.pipelines import method_resources
from ped_pipeline.pipelines.reachability import create_pipeline
from ped_pipeline.trajectories import (
    ChunkingSettings,
    IngestSettings,
    chunk_tracks,
    drop_stationary,
    ingest_recordings,
    split_tracks,
)
from ped_pipeline.trajectories.context import CONTEXT_COLUMNS

# The environment's parameters as `kedro run --env=ethucy` resolves them (at import: reading them
# imports MLflow, which starts a process once).
PARAMS = project_parameters("ethucy", {})
CLUSTER_INPUTS = (
    "embeddings",
    "raw_feature_standardiser",
    "raw_cluster_index",
    "transformer_cluster_index",
)


def _files() -> dict[str, str]:
    """Four pedestrians per file, each walking straight at its own constant velocity for 24 rows
    (9.6 s): one instance each (rows 0–7 observed, 8–19 predicted)."""
    files = {}
    for n, name in enumerate(ETHUCY_FILES):
        lines = []
        for ped in range(1, 5):
            velocity = np.array([np.cos(ped + n), np.sin(ped + n)]) * (0.8 + 0.1 * ped)
            start = np.array([2.0 * ped, 1.0 + n])
            for row in range(24):
                x, y = start + velocity * 0.4 * row
                lines.append(f"{10 * (row + 3 * ped)}\t{ped}.0\t{x:.6f}\t{y:.6f}")
        files[name] = "\n".join(lines) + "\n"
    return files


class KeptDataset(MemoryDataset):
    """A MemoryDataset the runner does not release, so the test can read every output."""

    def _release(self) -> None:
        pass


def test_leave_one_scene_out_on_synthetic_files():
    params = PARAMS
    ingest = IngestSettings.from_params(
        raw_format=params["raw_format"],
        frame_rate=params["frame_rate"],
        dt=params["dt"],
        strict=params["strict"],
        ingest=params["ingest"],
    )
    tracks, _, _ = ingest_recordings(
        {name: (lambda t=text: t) for name, text in _files().items()},
        ingest,
        intersections=params["intersections"],
        suffix=".txt",
    )
    tracks, _ = drop_stationary(tracks, "both", None)
    chunking = ChunkingSettings.from_params(params["chunking"])
    chunks, _ = chunk_tracks(tracks, chunking.chunk_length, chunking.min_chunk_length)
    split = split_tracks(tracks, params["split"]["fractions"], params["split"]["seed"])
    reachability = params["reachability"] | {"methods": ["physics"], "n_jobs": 1, "progress": False}
    catalog = DataCatalog(
        {
            "tracks": MemoryDataset(tracks),
            "chunks": MemoryDataset(chunks),
            "track_split": MemoryDataset(split),
            "params:intersections": MemoryDataset(params["intersections"]),
            "params:raw_dir": MemoryDataset("unused"),
            "params:reachability": MemoryDataset(reachability),
            "params:reachability.steps": MemoryDataset(reachability["steps"]),
            "params:reachability.regions": MemoryDataset(reachability["regions"]),
            "params:chunking.chunk_length": MemoryDataset(chunking.chunk_length),
            # no context known (every instance "unknown": one group for coverage by context)
            "chunk_context": MemoryDataset(pd.DataFrame(columns=list(CONTEXT_COLUMNS))),
            "params:dt": MemoryDataset(params["dt"]),
            **{name: MemoryDataset("unused") for name in CLUSTER_INPUTS},
            "params:cluster": MemoryDataset(params["cluster"]),
            "params:train": MemoryDataset(params["train"]),
            "params:evaluation": MemoryDataset(params["evaluation"]),
            "params:calibration": MemoryDataset(params["calibration"] | {"resamples": 20}),
        }
    )
    outputs = ("reachable_sets", "displacement_errors", "calibration_by_place")
    for name in outputs:
        catalog[name] = KeptDataset()
    SequentialRunner().run(create_pipeline() + method_resources.create_pipeline(), catalog)
    sets = catalog.load("reachable_sets")
    scene_of_fold = sets.groupby("fold")["intersection"].unique().map(list).to_dict()
    assert scene_of_fold == {0: ["eth"], 1: ["hotel"], 2: ["univ"], 3: ["zara1"], 4: ["zara2"]}
    assert {len(g) for g in sets["gauge_per_step"]} == {12}  # 12 predicted frames
    errors = catalog.load("displacement_errors")
    assert errors["place"].tolist() == ["eth", "hotel", "univ", "zara1", "zara2", "mean of places"]
    assert errors["instances"].tolist() == [4, 4, 8, 4, 4, 24]
    # Straight walkers at constant velocity: the causal v₀ forecasts them exactly.
    np.testing.assert_allclose(errors[["ade", "fde"]].to_numpy(dtype=float), 0.0, atol=1e-4)
    places = catalog.load("calibration_by_place")
    assert sorted(places["place"].unique()) == ["eth", "hotel", "univ", "zara1", "zara2"]
    assert set(places["step"]) == {12}


# What conf/ethucy's reachability section sets (the protocol); everything else is base's.
ETHUCY_REACHABILITY_KEYS = ("intersections", "cv_folds", "cv_by", "steps", "v0", "v0_rows")


def test_the_environment_changes_only_the_causal_window_of_the_ingest():
    """conf/ethucy sets ``ingest.causal_window`` alone; every other ingest key is base's (the
    environment's parameters merge into base's key by key), and the SinD-chosen settings of
    conf/base reach the run unchanged but the adaptive difficulty's velocity rows, which the
    8-row window bounds (2 · v0_rows + 1 ≤ 8)."""
    import yaml
    from conftest import PROJECT_ROOT

    base = yaml.safe_load((PROJECT_ROOT / "conf/base/parameters_data_processing.yml").read_text())
    assert PARAMS["ingest"] == {**base["ingest"], "causal_window": 3}
    assert base["ingest"]["causal_window"] == 7  # SinD's, at 10 Hz
    base_params = project_parameters("base", {})
    for section in ("evaluation", "cluster", "predict", "train", "embed"):
        assert PARAMS[section] == base_params[section], section
    adaptive = {**base_params["calibration"]["adaptive"], "v0_rows": 3}
    assert PARAMS["calibration"] == {**base_params["calibration"], "adaptive": adaptive}
    reachability = {
        k: v for k, v in PARAMS["reachability"].items() if k not in ETHUCY_REACHABILITY_KEYS
    }
    assert reachability == {
        k: v for k, v in base_params["reachability"].items() if k not in ETHUCY_REACHABILITY_KEYS
    }


def test_a_leave_one_scene_out_run_builds_a_predictor_of_8_rows_at_0_4_s():
    """The predictor folder of this environment (``cv_by: intersection``) is one fold by track
    over the train + validation tracks, and its predictor reads 8 rows 0.4 s apart, as recorded
    in its parameters (``chunking``, reachability's ``options.dt``)."""
    from ped_pipeline.predict import PredictInputError
    from ped_pipeline.predict.bundle import assemble_bundle
    from ped_pipeline.predict.predictor import Predictor
    from ped_pipeline.selection.instances import build_instances
    from ped_pipeline.selection.settings import with_dt

    params = PARAMS
    ingest = IngestSettings.from_params(
        raw_format=params["raw_format"],
        frame_rate=params["frame_rate"],
        dt=params["dt"],
        strict=params["strict"],
        ingest=params["ingest"],
    )
    tracks, _, _ = ingest_recordings(
        {name: (lambda t=text: t) for name, text in _files().items()},
        ingest,
        intersections=params["intersections"],
        suffix=".txt",
    )
    chunks, _ = chunk_tracks(tracks, 8, 2)
    split = split_tracks(tracks, params["split"]["fractions"], params["split"]["seed"])
    labels = chunks[["chunk_id"]].drop_duplicates().assign(label="unlabeled")
    reachability = params["reachability"] | {"methods": [], "n_jobs": 1, "progress": False}
    bundle = assemble_bundle(
        chunks=chunks,
        track_split=split,
        chunk_labels=labels,
        instances=build_instances(tracks, None, chunk_length=8, horizon=12),
        regions={},
        parameters={
            "reachability": with_dt(reachability, params["dt"]),
            "cluster": params["cluster"],
            "evaluation": params["evaluation"],
            "ingest": params["ingest"],
            "chunking": params["chunking"],
            "intersections": sorted(params["intersections"]),
        },
    )
    # History: every train + validation track (the split has no test tracks), all scenes.
    history = set(split.loc[split["split"].isin(["train", "validation"]), "track_id"])
    assert set(bundle.history_chunks["track_id"]) == history
    predictor = Predictor.from_bundle(bundle)
    assert (predictor.ingest.observed_rows, predictor.ingest.dt, predictor.steps) == (8, 0.4, 12)
    t = np.arange(9) * 0.4
    walk = {"x": 1.0 + 0.9 * t, "y": 2.0 - 0.3 * t, "t": t}
    [answer] = predictor.predict(walk, intersection="zara1", methods="physics")
    assert len(answer.sets) == 12
    # The box's centre at 4.8 s: p0 (t = 3.2 s) + v0 · 4.8 s, i.e. the walk at t = 8 s.
    np.testing.assert_allclose(
        answer.sets[-1].zonotope.center, [1.0 + 0.9 * 8.0, 2.0 - 0.3 * 8.0], atol=1e-6
    )
    with pytest.raises(PredictInputError, match="need >= 8 samples, got 7"):
        predictor.predict({k: v[:7] for k, v in walk.items()}, intersection="zara1")
