"""replay: predictor + tracks + track_split → the latency table, its summary, the plotly figure
(JSON and HTML) and the GIF of one recording (docs/predict.md, "Replay"). Runs only when named:
``kedro run --pipelines=replay`` after a run."""

from kedro.pipeline import Node, Pipeline

from .nodes import replay_node


def create_pipeline(**kwargs) -> Pipeline:
    return Pipeline(
        [
            Node(
                replay_node,
                inputs=["predictor", "tracks", "track_split", "params:replay"],
                outputs=[
                    "replay_latency",
                    "replay_summary",
                    "replay_figure",
                    "replay_html",
                    "replay_gif",
                ],
                name="replay_recording_node",
            ),
        ]
    )
