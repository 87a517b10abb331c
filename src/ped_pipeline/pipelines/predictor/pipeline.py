"""predictor: the run's products → the default method (inner CV on the train + validation
tracks) → the predictor folder (training side); observed tracks → sets (the inference pipeline of
the run's MLflow model, docs/predict.md)."""

from kedro.pipeline import Node, Pipeline

from .nodes import assemble_predictor, choose_default, predict_observed

INPUT_NAME = "observed_tracks"  # what a caller of the MLflow model sends
PREDICTOR = "predictor"  # the folder inference reads (the model's one artifact)
OUTPUT_NAME = "predicted_sets"  # what the MLflow model answers


def create_pipeline(**kwargs) -> Pipeline:
    return Pipeline(
        [
            Node(
                choose_default,
                inputs=["method_resources", "params:predict", "params:calibration"],
                outputs=["default_method_table", "default_method"],
                name="choose_default_method_node",
            ),
            Node(
                assemble_predictor,
                inputs={
                    name: name
                    for name in (
                        "method_resources",
                        "intersection_regions",
                        "encoder_model",
                        "encoder_normalisation",
                        "calibration",
                        "default_method",
                        "mondrian_calibration",
                        "difficulty_models",
                    )
                }
                | {
                    name: f"params:{name}"
                    for name in (
                        "reachability",
                        "cluster",
                        "evaluation",
                        "embed",
                        "predict",
                        "ingest",
                        "chunking",
                        "intersections",
                        "dt",
                        "context",
                    )
                }
                | {"calibration_params": "params:calibration"},
                outputs=PREDICTOR,
                name="assemble_predictor_node",
            ),
        ]
    )


def inference_pipeline() -> Pipeline:
    """The MLflow model's pipeline: ``predictor`` (one folder) + ``observed_tracks`` → sets."""
    return Pipeline(
        [
            Node(
                predict_observed,
                inputs=[PREDICTOR, INPUT_NAME],
                outputs=OUTPUT_NAME,
                name="predict_observed_node",
            )
        ]
    )
