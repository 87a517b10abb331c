"""context_clusters through the reachability stage's nodes on the SinD sample (in memory, no Kedro
session): the context of every chunk from the data_processing node, the method in the reachable
sets, its coarser steps as fallbacks, and its calibrated row beside raw_clusters' in the
calibration summary (split conformal, the raw space fitted on the train-only history)."""

from __future__ import annotations

import pandas as pd
import pytest
from conftest import project_parameters

from ped_pipeline.pipelines.method_resources.nodes import (
    add_chunk_context,
    assemble_method_resources,
)
from ped_pipeline.pipelines.reachability.nodes import (
    build_reachability_instances,
    calibrate_methods,
    compute_calibration_sets,
    compute_reachable_sets,
    summarise_reachable_sets,
)

pytestmark = pytest.mark.integration  # the stage's two sets nodes on the sample: ~20 s loaded

METHODS = ["raw_clusters", "context_clusters", "physics"]


@pytest.fixture(scope="module")
def context_run(sind_in_process, sind_root, sind_chunk_context):
    params = project_parameters("sind", {"raw_dir": str(sind_root)})
    chunk_context = sind_chunk_context
    reachability = {**params["reachability"], "methods": METHODS, "n_jobs": 1, "progress": False}
    evaluation = {**params["evaluation"], "context_clusters": {"space": "raw", "min_history": 10}}
    without_context = assemble_method_resources(
        build_reachability_instances(sind_in_process.tracks, reachability["steps"]),
        sind_in_process.chunks,
        sind_in_process.track_split,
        pd.DataFrame({"chunk_id": pd.Series(dtype=str), "label": pd.Series(dtype=str)}),
        None,  # no embeddings, no cluster stage: the raw space is fitted on each fold's bank
        None,
        None,
        None,
        reachability,
        params["cluster"],
        params["train"],
        evaluation,
        params["dt"],
    )
    resources = add_chunk_context(without_context, chunk_context)
    sets = compute_reachable_sets(resources)
    calibration_sets = compute_calibration_sets(resources)
    summary = calibrate_methods(sets, calibration_sets, params["calibration"], resources)[1]
    markdown = summarise_reachable_sets(sets, resources)[2]
    return sets, calibration_sets, summary, markdown, chunk_context


def test_context_clusters_is_calibrated_beside_raw_clusters(context_run):
    sets, calibration_sets, summary, markdown, chunk_context = context_run
    assert set(sets["method"]) == set(METHODS) == set(calibration_sets["method"])
    final = summary[summary["step"] == 48].set_index(["method", "level"])
    for level in (0.90, 0.95):
        assert final.loc[("context_clusters", level), "n"] == final.loc[("physics", level), "n"]
        assert final.loc[("context_clusters", level), "mean_area"] > 0
    own = calibration_sets[calibration_sets["method"] == "context_clusters"]
    status = own["status"]
    assert status.str.match(r"^(ok|fallback_(coarser|history|physics):[\w+]+)$").all()
    # every coarser step served someone on the sample, and the counts reach the summary
    coarser = status[status.str.startswith("fallback_coarser")].value_counts()
    assert (status == "ok").any() and len(coarser) >= 2
    assert "Context clusters" in markdown and "fallback_coarser:" in markdown
    # a pedestrian whose signal is unknown never has a key with the signal
    signal = chunk_context.set_index("chunk_id")["signal_state"]
    unknown = own[own["chunk_id"].map(signal).eq("unknown")]
    assert len(unknown) and not unknown["status"].str.contains("signal_state").any()
    assert not (unknown["status"] == "ok").any()
