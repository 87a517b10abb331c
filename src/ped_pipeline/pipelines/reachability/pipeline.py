"""reachability: regions → oracle labels; tracks → instances; method_resources (the registry adds
its node) → reachable_sets → summary, the difficulty of adaptive calibration (fitted on train
tracks) and calibration (without CV on calibration_sets, train-only history) → the equal-coverage
Table I, the calibration per place, the constant-velocity ADE / FDE per place and every method's
set-centre ADE / FDE."""

from kedro.pipeline import Node, Pipeline

from .nodes import (
    build_intersection_regions,
    build_reachability_instances,
    calibrate_methods,
    calibration_per_context,
    calibration_per_place,
    compute_calibration_sets,
    compute_reachable_sets,
    constant_velocity_errors,
    equal_coverage_table_i,
    fit_calibration_difficulty,
    label_history_chunks,
    set_centre_errors,
    summarise_reachable_sets,
)


def create_pipeline(demo_regions: bool = False, **kwargs) -> Pipeline:
    """The stage; ``demo_regions=True`` (the registry's ``demo`` pipeline) adds the demo's regions
    (``demo_regions``, written by demo_data) to the configured intersections' regions."""
    return Pipeline(
        [
            Node(
                build_intersection_regions,
                inputs=[
                    "params:intersections",
                    "params:raw_dir",
                    "params:reachability.regions",
                    *(["demo_regions"] if demo_regions else []),
                ],
                outputs="intersection_regions",
                name="build_intersection_regions_node",
            ),
            Node(
                label_history_chunks,
                inputs=["chunks", "intersection_regions"],
                outputs="chunk_labels",
                name="label_chunks_node",
            ),
            Node(
                build_reachability_instances,
                inputs=["tracks", "params:reachability.steps", "params:chunking.chunk_length"],
                outputs="reachability_instances",
                name="build_instances_node",
            ),
            Node(
                compute_reachable_sets,
                inputs="method_resources",  # what the methods need (docs/evaluation.md)
                outputs="reachable_sets",
                name="compute_reachable_sets_node",
            ),
            Node(
                compute_calibration_sets,
                inputs="method_resources",
                outputs="calibration_sets",
                name="compute_calibration_sets_node",
            ),
            Node(
                summarise_reachable_sets,
                inputs=["reachable_sets", "method_resources"],
                outputs=[
                    "reachability_summary",
                    "reachability_summary_table",
                    "reachability_summary_markdown",
                    "reachability_metrics",
                ],
                name="summarise_reachable_sets_node",
            ),
            Node(
                fit_calibration_difficulty,
                inputs=[
                    "reachable_sets",
                    "calibration_sets",
                    "chunk_context",
                    "params:calibration",
                    "method_resources",
                ],
                outputs=["difficulty_models", "calibration_difficulty"],
                name="fit_calibration_difficulty_node",
            ),
            Node(
                calibrate_methods,
                inputs=[
                    "reachable_sets",
                    "calibration_sets",
                    "params:calibration",
                    "method_resources",
                    "calibration_difficulty",
                ],
                outputs=[
                    "calibration",
                    "calibration_summary",
                    "calibration_summary_markdown",
                    "calibration_metrics",
                    "calibration_figure",
                ],
                name="calibrate_methods_node",
            ),
            Node(
                equal_coverage_table_i,
                inputs=[
                    "reachable_sets",
                    "calibration_sets",
                    "calibration",
                    "params:calibration",
                    "params:dt",
                ],
                outputs=["table_i_calibrated", "table_i_calibrated_markdown"],
                name="equal_coverage_table_i_node",
            ),
            Node(
                calibration_per_place,
                inputs=["reachable_sets", "calibration_sets", "calibration", "params:calibration"],
                outputs=["calibration_by_place", "calibration_by_place_markdown"],
                name="calibration_per_place_node",
            ),
            Node(
                calibration_per_context,
                inputs=[
                    "reachable_sets",
                    "calibration_sets",
                    "chunk_context",
                    "params:calibration",
                ],
                outputs=[
                    "calibration_by_context",
                    "mondrian_calibration",
                    "calibration_by_context_markdown",
                    "calibration_by_context_metrics",
                ],
                name="calibration_per_context_node",
            ),
            Node(
                constant_velocity_errors,
                inputs=["reachable_sets", "method_resources"],
                outputs=["displacement_errors", "displacement_errors_markdown"],
                name="constant_velocity_errors_node",
            ),
            Node(
                set_centre_errors,
                inputs=["reachable_sets", "calibration_sets", "params:dt"],
                outputs=["centre_errors", "centre_errors_markdown"],
                name="set_centre_errors_node",
            ),
        ]
    )
