"""demo_data: demo parameters → recordings (raw_recordings), traffic lights, regions, ground truth."""

from kedro.pipeline import Node, Pipeline

from .nodes import demo_ground_truth, demo_recordings, generate_demo_data


def create_pipeline(**kwargs) -> Pipeline:
    return Pipeline(
        [
            Node(
                generate_demo_data,
                inputs="params:demo",
                outputs=["demo_tracks", "demo_traffic_lights", "demo_regions"],
                name="generate_demo_node",
            ),
            Node(
                demo_recordings,
                inputs=["demo_tracks", "params:raw_dir", "params:demo.output_dir"],
                outputs="raw_recordings",
                name="demo_recordings_node",
            ),
            Node(
                demo_ground_truth,
                inputs=["demo_tracks", "params:chunking"],
                outputs=["demo_ground_truth_frames", "demo_ground_truth_chunks"],
                name="demo_ground_truth_node",
            ),
        ]
    )
