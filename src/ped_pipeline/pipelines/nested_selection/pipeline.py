"""nested_selection: chunks + track_split + instances + chunk labels → per held-out intersection the
setting chosen on the others, scored on it → report, candidates, metrics."""

from kedro.pipeline import Node, Pipeline

from .nodes import nested_selection


def create_pipeline(**kwargs) -> Pipeline:
    return Pipeline(
        [
            Node(
                nested_selection,
                inputs=[
                    "chunks",
                    "track_split",
                    "reachability_instances",
                    "chunk_labels",
                    "params:nested_selection",
                    "params:tune",
                    "params:train",
                    "params:cluster",
                    "params:reachability",
                    "params:evaluation",
                    "params:calibration",
                    "params:dt",
                ],
                outputs=[
                    "nested_selection_table",
                    "nested_selection_candidates",
                    "nested_selection_metrics",
                ],
                name="nested_selection_node",
            ),
        ]
    )
