"""Project-wide checks: every pipeline registered (a namespace each), every dataset on a layer in
an acyclic order, and documented."""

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
STAGES = ("data_processing", "train", "embed", "cluster", "reachability", "evaluation", "predictor")
PIPELINES = {
    *STAGES,
    "demo_data",
    "demo_scoring",
    "demo",
    "tianjin_scenarios",
    "tune",
    "replay",
    "nested_selection",
}
LAYER_ORDER = (
    "raw",
    "intermediate",
    "primary",
    "feature",
    "model_input",
    "models",
    "model_output",
    "reporting",
)


@pytest.fixture(scope="module")
def catalog_config() -> dict:
    bootstrap_project(ROOT)
    loader = OmegaConfigLoader(str(ROOT / "conf"), **CONFIG_LOADER_ARGS, env="base")
    return {name: entry for name, entry in loader["catalog"].items() if not name.startswith("_")}


def _names(pipeline) -> set[str]:
    return {node.name for node in pipeline.nodes}


def test_default_is_the_stages_and_demo_adds_the_demo_pipelines(catalog_config):
    assert set(pipelines) == {*PIPELINES, "__default__"}
    assert _names(pipelines["__default__"]) == set().union(*(_names(pipelines[s]) for s in STAGES))
    demo_only = _names(pipelines["demo_data"]) | _names(pipelines["demo_scoring"])
    assert _names(pipelines["demo"]) == _names(pipelines["__default__"]) | demo_only
    # the Tianjin scenarios only where named (data with the scenario tracks: --env=sind)
    # (their own nodes: the method_resources node they share with the stages is in every run)
    scenarios = {
        n.name for n in pipelines["tianjin_scenarios"].nodes if n.namespace != "reachability"
    }
    assert not scenarios & _names(pipelines["demo"])
    demo_inputs = {"demo_regions", "demo_ground_truth_chunks"}
    assert not demo_inputs & pipelines["__default__"].all_inputs()
    assert demo_inputs <= pipelines["demo"].all_inputs()
    for name in PIPELINES - {"demo"}:  # one namespace per pipeline; dataset names unprefixed
        # (and reachability's node that assembles method_resources, in the stages that read it)
        namespaces = {node.namespace for node in pipelines[name].nodes}
        resources = {n.namespace for n in pipelines[name].nodes if "method_resources" in n.outputs}
        assert namespaces == {name} | resources and resources <= {"reachability"}
        assert not any("." in d for d in pipelines[name].datasets() if not d.startswith("params:"))


def test_layers_never_go_back_along_a_node_or_across_a_stage(catalog_config):
    """The layer order rule of docs/architecture.md, which kedro viz needs to draw layers: a
    dataset's layer is at or after the layer of every dataset upstream of it, through the nodes
    and through the stages (kedro viz draws a collapsed stage as one node)."""
    rank = {
        name: LAYER_ORDER.index(entry["metadata"]["kedro-viz"]["layer"])
        for name, entry in catalog_config.items()
        if "layer" in entry.get("metadata", {}).get("kedro-viz", {})
    }
    for pipeline_name in ("__default__", "demo"):
        pipeline = pipelines[pipeline_name]
        upstream: dict[str, int] = {}  # dataset → latest layer rank above it
        for node in pipeline.nodes:
            above = max(
                (max(upstream.get(i, -1), rank.get(i, -1)) for i in node.inputs), default=-1
            )
            for output in node.outputs:
                assert rank.get(output, above) >= above, (
                    f"{pipeline_name}: {output} ({LAYER_ORDER[rank[output]]}) is written by "
                    f"{node.name} from {LAYER_ORDER[above]} data"
                )
                upstream[output] = above
        for stage in {node.namespace for node in pipeline.nodes}:
            inside = pipeline.only_nodes_with_namespaces([stage])
            outside = pipeline - inside  # the stage box's outputs, as kedro viz counts them:
            shown = inside.outputs() | (outside.inputs() & inside.all_outputs())
            read = [rank[i] for i in inside.inputs() if i in rank]
            written = [o for o in shown if o in rank]
            late = max(read, default=-1)
            early = [o for o in written if rank[o] < late]
            assert not early, f"stage {stage} reads {LAYER_ORDER[late]} data but writes {early}"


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
