"""Project-wide checks: every pipeline registered, every dataset on a layer and documented."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from kedro.config import OmegaConfigLoader
from kedro.framework.project import pipelines
from kedro.framework.startup import bootstrap_project

from ped_pipeline.settings import CONFIG_LOADER_ARGS

ROOT = Path(__file__).resolve().parents[1]
LAYERS = {
    "raw",
    "intermediate",
    "primary",
    "feature",
    "model_input",
    "models",
    "model_output",
    "reporting",
}
PIPELINES = {"data_processing", "demo_data", "train", "embed", "cluster", "reachability"}


@pytest.fixture(scope="module")
def catalog_config() -> dict:
    bootstrap_project(ROOT)
    loader = OmegaConfigLoader(str(ROOT / "conf"), **CONFIG_LOADER_ARGS, env="base")
    return {name: entry for name, entry in loader["catalog"].items() if not name.startswith("_")}


def test_pipelines_registered_and_default_is_their_sum(catalog_config):
    registered = set(pipelines) - {"__default__"}
    assert PIPELINES <= registered
    default_nodes = {n.name for n in pipelines["__default__"].nodes}
    assert default_nodes == {n.name for name in registered for n in pipelines[name].nodes}


def test_every_persisted_dataset_sits_on_a_layer(catalog_config):
    for name, entry in catalog_config.items():
        if "metrics" in entry["type"].lower():
            continue  # MLflow metrics live only in MLflow
        layer = entry.get("metadata", {}).get("kedro-viz", {}).get("layer")
        assert layer in LAYERS, f"{name} has no kedro-viz layer"
        path = (
            entry.get("filepath")
            or entry.get("path")
            or entry.get("dataset", {}).get("filepath", "")
        )
        if path:  # resolved with the base data root
            assert re.match(r"data/0[1-8]_[a-z_]+/", path + "/"), (
                f"{name} is not below a layer folder: {path}"
            )


def test_architecture_doc_names_every_dataset_and_pipeline(catalog_config):
    text = (ROOT / "docs" / "architecture.md").read_text()
    missing = [name for name in catalog_config if f"`{name}`" not in text]
    assert not missing, f"docs/architecture.md does not describe {missing}"
    assert all(f"`{p}`" in text for p in PIPELINES)
