"""The run's MLflow model: kedro-mlflow's ``pipeline_ml_factory`` of a training pipeline and the
predictor's inference pipeline, logged as the pyfunc model ``reachable_sets_predictor`` with a
signature and an input example (docs/predict.md, "Serving"). The example is the run's own
(:class:`~ped_pipeline.hooks.model_example.ModelInputExampleHook`): a fixed one would name a place
or coordinates a run on other data does not know, and MLflow's check of it would fail."""

from __future__ import annotations

from kedro.pipeline import Pipeline
from kedro_mlflow.pipeline import pipeline_ml_factory
from kedro_mlflow.pipeline.pipeline_ml import PipelineML
from mlflow.models import ModelSignature
from mlflow.types import ColSpec, Schema
from mlflow.types.schema import AnyType

from ped_pipeline.predict.predictor import MODEL_NAME

from .pipeline import INPUT_NAME, OUTPUT_NAME, PREDICTOR, inference_pipeline

# What a caller sends: x, y always; vx … ay for samples at 10 Hz, or t for raw positions; the
# pedestrian id and intersection per row; method and level once per request; frame (true) or
# deadline_ms once per request: the rows are a frame, every pedestrian from its last window
# (docs/predict.md, "Frames"); answer (full | compact) once per request; the live signal the
# pedestrian faces (its last row's), unknown when absent.
SIGNATURE = ModelSignature(
    inputs=Schema(
        [
            ColSpec("string", "pedestrian", required=False),
            ColSpec("string", "intersection", required=False),
            ColSpec("double", "x"),
            ColSpec("double", "y"),
            *(ColSpec("double", c, required=False) for c in ("vx", "vy", "ax", "ay", "t")),
            ColSpec("string", "method", required=False),
            ColSpec(AnyType(), "level", required=False),  # a number, or "none": raw sets
            ColSpec("boolean", "frame", required=False),
            ColSpec("double", "deadline_ms", required=False),
            ColSpec("string", "answer", required=False),  # full | compact (no vertices)
            ColSpec(AnyType(), "signal_state", required=False),  # red | green | yellow | 0 | 1 | 3
            ColSpec("double", "signal_age_s", required=False),
        ]
    )
)


def predictor_model(training: Pipeline) -> PipelineML:
    """``training`` with the predictor's inference pipeline attached: ``kedro run`` of it logs the
    MLflow model ``reachable_sets_predictor`` (its one artifact: the ``predictor`` folder).

    The result must be the registered pipeline itself: summing it with another pipeline makes it a
    plain ``Pipeline`` again (no model logged).
    """
    return pipeline_ml_factory(
        training=training,
        inference=inference_pipeline(),
        input_name=INPUT_NAME,
        # every dataset of the inference run passed by reference, its output too (kedro-mlflow's
        # string form leaves the output to Kedro's default, a deep copy of the whole answer on
        # save and on load: ~0.5 s for a frame of 32)
        kpm_kwargs={"copy_mode": dict.fromkeys([PREDICTOR, INPUT_NAME, OUTPUT_NAME], "assign")},
        log_model_kwargs={
            "name": MODEL_NAME,
            "signature": SIGNATURE,
            "pip_requirements": ["ped_pipeline"],
        },
    )
