"""``reachability.backend: ray`` on the SinD sample: the same ``reachable_sets`` rows as the process
pool (cluster spaces fitted per fold, so Annoy indexes travel to the Ray workers), and the one-line
error without the extra."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import yaml

from ped_pipeline.clustering import chunk_history, fit_raw_space
from ped_pipeline.datasets.annoy_index import AnnoyIndexDataset
from ped_pipeline.errors import UserError
from ped_pipeline.parallel.runtime import require_ray
from ped_pipeline.reachability import ReachabilityOptions
from ped_pipeline.selection.clusters import cluster_resources
from ped_pipeline.selection.engine import run_methods
from ped_pipeline.selection.instances import build_instances
from ped_pipeline.selection.methods import methods
from ped_pipeline.selection.oracle import label_chunks
from ped_pipeline.selection.regions import intersection_regions
from ped_pipeline.selection.settings import SelectionSettings

ROOT = Path(__file__).resolve().parents[2]
CLUSTER = yaml.safe_load((ROOT / "conf/base/parameters_cluster.yml").read_text())["cluster"]
REACHABILITY = yaml.safe_load((ROOT / "conf/base/parameters_reachability.yml").read_text())[
    "reachability"
]


def _reachable_sets(
    sind_in_process, sind_root: Path, backend: str, resources, **settings
) -> pd.DataFrame:
    chunks, split = sind_in_process.chunks, sind_in_process.track_split
    regions = {"Changchun": {"regions": str(ROOT / "conf/sind/regions/Changchun.geojson")}}
    return run_methods(
        build_instances(sind_in_process.tracks, None),
        chunks,
        split,
        label_chunks(chunks, intersection_regions(regions, sind_root, ROOT)),
        settings=SelectionSettings.from_params(
            {
                **REACHABILITY,
                "intersections": ["Changchun"],
                "n_jobs": 2,
                "progress": False,
                "backend": backend,
                **settings,
            }
        ),
        options=ReachabilityOptions(**REACHABILITY["options"]),
        methods=methods(resources),
    )


@pytest.mark.integration
def test_ray_backend_gives_the_process_pools_reachable_sets_row_for_row(sind_in_process, sind_root):
    split = sind_in_process.track_split
    resources = cluster_resources(
        method_params={}, cluster_params=CLUSTER, embeddings=None, track_split=split, cv_folds=3
    )
    methods_ = {"methods": ["baseline", "labeling", "raw_clusters", "physics"], "cv_folds": 3}
    pool = _reachable_sets(sind_in_process, sind_root, "process", resources, **methods_)
    ray = _reachable_sets(sind_in_process, sind_root, "ray", resources, **methods_)
    # every instance of Changchun's 3 folds × 4 methods, some served by per-fold cluster spaces
    assert len(pool) == 4 * pool["instance_id"].nunique() > 100
    assert (pool.loc[pool["method"] == "raw_clusters", "status"] == "ok").mean() > 0.5
    # the same rows in the same order; only the measured wall time per row differs
    pd.testing.assert_frame_equal(pool.drop(columns="time_s"), ray.drop(columns="time_s"))


@pytest.mark.integration
def test_ray_backend_serves_the_cluster_stages_index_loaded_from_its_file(
    sind_in_process, sind_root, tmp_path
):
    # without CV the cluster stage's index serves: here saved and loaded as the catalog does
    # (memory-mapped from its file), so the Ray workers get it from a file of their own
    chunks, split = sind_in_process.chunks, sind_in_process.track_split
    _, raw = fit_raw_space(chunks, chunk_history(chunks, split), CLUSTER)
    AnnoyIndexDataset(str(tmp_path / "raw.ann")).save(raw.index)
    index = AnnoyIndexDataset(str(tmp_path / "raw.ann")).load()
    resources = cluster_resources(
        method_params={},
        cluster_params=CLUSTER,
        embeddings=None,
        raw_standardiser=raw.standardiser.to_dict(),
        raw_index=index,
        track_split=split,
        cv_folds=None,
    )
    only = {"methods": ["raw_clusters", "physics"]}
    pool = _reachable_sets(sind_in_process, sind_root, "process", resources, **only)
    ray = _reachable_sets(sind_in_process, sind_root, "ray", resources, **only)
    assert {r["source"] for r in resources.fold_log} == {"cluster stage"}
    assert (pool.loc[pool["method"] == "raw_clusters", "status"] == "ok").mean() > 0.5
    pd.testing.assert_frame_equal(pool.drop(columns="time_s"), ray.drop(columns="time_s"))


def test_an_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="backend must be one of"):
        SelectionSettings.from_params({"backend": "dask"})


def test_without_the_extra_the_error_names_it():
    with pytest.raises(UserError) as error:
        require_ray("--pipelines=tune", module="ray_is_not_installed")
    message = error.value.format_message()
    assert "--pipelines=tune needs Ray" in message and '".[ray]"' in message
    assert "\n" not in message
