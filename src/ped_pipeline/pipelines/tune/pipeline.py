"""tune: chunks + track_split + tracks → Ray Tune search → best parameters, trial table, metrics."""

from kedro.pipeline import Node, Pipeline

from .nodes import tune_hyperparameters


def create_pipeline(**kwargs) -> Pipeline:
    return Pipeline(
        [
            Node(
                tune_hyperparameters,
                inputs=[
                    "chunks",
                    "track_split",
                    "tracks",
                    "params:tune",
                    "params:train",
                    "params:cluster",
                    "params:reachability",
                    "params:evaluation",
                    "params:dt",
                ],
                outputs=["tune_best_params", "tune_trials", "tune_metrics"],
                name="tune_hyperparameters_node",
            ),
        ]
    )
