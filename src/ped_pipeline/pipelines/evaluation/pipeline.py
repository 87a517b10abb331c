"""evaluation: reachable_sets → table_i, summary, figures (the Tianjin scenarios: their own
pipeline, ``tianjin_scenarios``).

The cluster methods themselves run inside the reachability pipeline's
``compute_reachable_sets_node``; the nodes read the run's settings from ``method_resources``
(the registry adds its node).
"""

from kedro.pipeline import Node, Pipeline

from . import nodes


def create_pipeline(**kwargs) -> Pipeline:
    return Pipeline(
        [
            Node(
                nodes.make_table_i,
                inputs=["reachable_sets", "method_resources", "table_i_calibrated"],
                outputs=["table_i", "table_i_markdown"],
                name="build_table_i_node",
            ),
            Node(
                nodes.summarise_evaluation,
                inputs=["reachable_sets", "method_resources"],
                outputs=["evaluation_summary", "evaluation_metrics"],
                name="summarise_evaluation_node",
            ),
            Node(
                nodes.plot_inclusion_vs_horizon,
                inputs=["reachable_sets", "method_resources"],
                outputs="inclusion_horizon_figure",
                name="plot_inclusion_vs_horizon_node",
            ),
            Node(
                nodes.plot_inclusion_vs_area,
                inputs=[
                    "evaluation_summary",
                    "compared_evaluation_summaries",
                    "reachable_sets",
                    "method_resources",
                ],
                outputs="inclusion_area_figure",
                name="plot_inclusion_vs_area_node",
            ),
            Node(
                nodes.plot_table_i_scenarios,
                inputs=[
                    "table_i",
                    "reachable_sets",
                    "intersection_regions",
                    "method_resources",
                ],
                outputs="table_i_scenarios_figure",
                name="plot_table_i_scenarios_node",
            ),
        ]
    )
