"""Project pipelines: the stages, ``__default__`` (every stage, on ``raw_dir``) and ``demo``.

Each registered pipeline is a Kedro namespace (``kedro viz`` draws it as one collapsible box);
``prefix_datasets_with_namespace=False`` keeps dataset and parameter names (and so file paths and
MLflow keys) as they are. ``register_pipelines`` cannot see the environment, so the demo is its own
pipeline: ``__default__`` processes whatever ``raw_dir`` holds and never generates or reads the
demo; ``demo`` generates the demo, runs every stage on it and scores the clusters against its
ground truth; ``tianjin_scenarios`` runs only when named, on data that has the paper's scenario
tracks (docs/architecture.md); so does ``tune``, the hyperparameter search (docs/scale.md).
"""

from __future__ import annotations

from collections.abc import Callable

from kedro.pipeline import Pipeline

from ped_pipeline.pipelines import (
    cluster,
    data_processing,
    demo_data,
    demo_scoring,
    embed,
    evaluation,
    method_resources,
    nested_selection,
    predictor,
    reachability,
    replay,
    tianjin_scenarios,
    train,
    tune,
)
from ped_pipeline.pipelines.predictor import predictor_model

# The stages, in the order data flows through them.
STAGES: dict[str, Callable[..., Pipeline]] = {
    "data_processing": data_processing.create_pipeline,
    "train": train.create_pipeline,
    "embed": embed.create_pipeline,
    "cluster": cluster.create_pipeline,
    "reachability": reachability.create_pipeline,
    "evaluation": evaluation.create_pipeline,
    "predictor": predictor.create_pipeline,
}
# Pipelines that only the demo has: its generator and the scores against its ground truth.
DEMO_ONLY: dict[str, Callable[..., Pipeline]] = {
    "demo_data": demo_data.create_pipeline,
    "demo_scoring": demo_scoring.create_pipeline,
}
# Pipelines for data that holds the paper's scenario tracks (the sind environment's SinD sample):
# run them by name, ``kedro run --env=sind --pipelines=__default__,tianjin_scenarios``.
SCENARIOS: dict[str, Callable[..., Pipeline]] = {
    "tianjin_scenarios": tianjin_scenarios.create_pipeline,
}
# Pipelines that run only when named: the hyperparameter search (extra `ray`, docs/scale.md) and
# the replay of a recording through a finished run's predictor (docs/predict.md, "Replay") and
# nested leave-one-intersection-out selection (docs/calibration.md).
ON_REQUEST: dict[str, Callable[..., Pipeline]] = {
    "tune": tune.create_pipeline,
    "replay": replay.create_pipeline,
    "nested_selection": nested_selection.create_pipeline,
}


# Pipelines whose nodes read ``method_resources``: each gets its node, so each still runs alone.
# The node is the reachability stage's (its namespace), equal in every copy: a sum of these
# pipelines holds it once, and the reachability namespace stays one box in kedro viz.
READ_METHOD_RESOURCES = ("reachability", "evaluation", "predictor", "tianjin_scenarios")


def _in_namespace(pipeline: Pipeline, name: str) -> Pipeline:
    return Pipeline(pipeline, namespace=name, prefix_datasets_with_namespace=False)


def _namespaced(pipeline: Pipeline, name: str) -> Pipeline:
    namespaced = _in_namespace(pipeline, name)
    if name in READ_METHOD_RESOURCES:
        namespaced += _in_namespace(method_resources.create_pipeline(), "reachability")
    return namespaced


def register_pipelines() -> dict[str, Pipeline]:
    """Register the project's pipelines.

    All of them, always (not Kedro's ``find_pipelines``, which in Kedro 1.7 loads only the
    pipelines a run names): ``demo`` is no folder, and the inputs hook looks up which pipeline
    writes a missing dataset.

    Returns:
        A mapping from pipeline names to ``Pipeline`` objects: each stage, demo and scenario
        pipeline (its own namespace), ``__default__`` (the stages) and ``demo``. ``__default__``,
        ``demo`` and ``predictor`` are kedro-mlflow ``PipelineML``: their run logs the MLflow model
        ``reachable_sets_predictor`` (docs/predict.md); each must be registered as it is (a sum
        with another pipeline is a plain ``Pipeline`` again).
    """
    pipelines = {
        name: _namespaced(create(), name)
        for name, create in (DEMO_ONLY | STAGES | SCENARIOS | ON_REQUEST).items()
    }
    pipelines["__default__"] = predictor_model(
        sum((pipelines[name] for name in STAGES), Pipeline([]))
    )
    demo_reachability = _namespaced(reachability.create_pipeline(demo_regions=True), "reachability")
    demo_stages = (pipelines[name] for name in STAGES if name != "reachability")
    pipelines["demo"] = predictor_model(
        sum(
            (pipelines["demo_data"], *demo_stages, demo_reachability, pipelines["demo_scoring"]),
            Pipeline([]),
        )
    )
    pipelines["predictor"] = predictor_model(pipelines["predictor"])
    return pipelines
