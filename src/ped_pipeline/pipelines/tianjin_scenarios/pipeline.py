"""tianjin_scenarios: the scenario tracks → scenario_reachable_sets and their table and figure.

Not part of ``__default__`` or ``demo``: only data holding the paper's scenario tracks (the SinD
sample of the ``sind`` environment) has results to give (docs/architecture.md, "Pipelines").
"""

from kedro.pipeline import Node, Pipeline

from . import nodes


def create_pipeline(**kwargs) -> Pipeline:
    return Pipeline(
        [
            Node(
                nodes.run_tianjin_scenarios,
                inputs=["intersection_regions", "method_resources"],
                outputs=[
                    "scenario_reachable_sets",
                    "tianjin_scenarios",
                    "tianjin_scenarios_markdown",
                    "tianjin_scenarios_figure",
                ],
                name="run_tianjin_scenarios_node",
            ),
        ]
    )
