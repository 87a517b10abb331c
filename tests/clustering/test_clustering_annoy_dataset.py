"""AnnoyIndexDataset: the index file plus its metadata survive a save/load round trip."""

import json

import numpy as np
import pytest
from kedro.io import DatasetError, MemoryDataset
from kedro.io.core import Version

from ped_pipeline.clustering import build_index
from ped_pipeline.datasets.annoy_index import AnnoyIndexDataset

RNG = np.random.default_rng(3)
VECTORS = RNG.normal(size=(80, 4))
LABELS = np.r_[np.full(10, -1), np.arange(70) % 3]
IDS = [f"Chongqing/6_22_NR_1/P{i}#0" for i in range(80)]


def _index():
    index = build_index(IDS, VECTORS, LABELS, n_trees=4, search_k=500, seed=5, k_nearest=3)
    index.threshold, index.threshold_info = 1.25, {"rule": "fixed", "value": 1.25}
    return index


def test_round_trip_keeps_metadata_and_answers(tmp_path):
    index = _index()
    dataset = AnnoyIndexDataset(filepath=str(tmp_path / "06_models" / "raw_cluster_index.ann"))
    assert not dataset.exists()
    dataset.save(index)
    assert dataset.exists()
    meta = json.loads((tmp_path / "06_models" / "raw_cluster_index.json").read_text())
    assert (meta["dimension"], meta["metric"], meta["n_trees"], meta["search_k"]) == (
        4,
        "euclidean",
        4,
        500,
    )
    assert meta["chunk_ids"] == IDS[10:] and meta["clusters"] == LABELS[10:].tolist()
    loaded = dataset.load()
    assert loaded.metadata() == index.metadata()
    queries = RNG.normal(size=(20, 4))
    before, after = index.assign(queries), loaded.assign(queries)
    for field in ("cluster", "nearest_cluster", "chunk_id", "accepted"):
        np.testing.assert_array_equal(getattr(after, field), getattr(before, field))
    np.testing.assert_allclose(after.distance, before.distance)
    dataset.save(loaded)  # over the file the loaded index maps
    np.testing.assert_array_equal(dataset.load().assign(queries).cluster, before.cluster)


def test_versioned_round_trip_and_missing_files(tmp_path):
    dataset = AnnoyIndexDataset(filepath=str(tmp_path / "idx.ann"), version=Version(None, None))
    dataset.save(_index())
    assert len(list(tmp_path.glob("idx.ann/*/idx.json"))) == 1
    assert dataset.load().metadata() == _index().metadata()
    with pytest.raises(DatasetError):
        AnnoyIndexDataset(filepath=str(tmp_path / "none.ann")).load()
    with pytest.raises(DatasetError, match="expected a ClusterIndex"):
        AnnoyIndexDataset(filepath=str(tmp_path / "x.ann")).save({"not": "an index"})


def test_memory_dataset_must_assign_not_copy():
    index = _index()
    memory = MemoryDataset(copy_mode="assign")
    memory.save(index)
    assert memory.load() is index
