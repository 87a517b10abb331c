"""data_processing: settings checked, then raw recordings → tracks → chunks → track_split, and
the context of every chunk at its t₀ (chunk_context)."""

from kedro.pipeline import Node, Pipeline

from .nodes import (
    check_settings,
    filter_tracks,
    ingest,
    join_chunk_context,
    make_chunks,
    make_split,
    summarise,
)


def create_pipeline(**kwargs) -> Pipeline:
    return Pipeline(
        [
            Node(
                check_settings,
                inputs=[
                    "params:raw_format",
                    "params:frame_rate",
                    "params:dt",
                    "params:strict",
                    "params:ingest",
                    "params:chunking",
                ],
                outputs=["ingest_settings", "chunking_settings"],
                name="check_settings_node",
            ),
            Node(
                ingest,
                inputs=["raw_recordings", "ingest_settings", "params:intersections"],
                outputs=["ingested_tracks", "quarantine", "ingest_report"],
                name="ingest_node",
            ),
            Node(
                filter_tracks,
                inputs=["ingested_tracks", "params:filter"],
                outputs=["tracks", "filter_report"],
                name="filter_tracks_node",
            ),
            Node(
                make_chunks,
                inputs=["tracks", "chunking_settings"],
                outputs=["chunks", "chunking_report"],
                name="make_chunks_node",
            ),
            Node(
                make_split,
                inputs=["chunks", "params:split"],
                outputs=["track_split", "split_report"],
                name="make_split_node",
            ),
            Node(
                join_chunk_context,
                inputs=[
                    "chunks",
                    "params:raw_dir",
                    "params:dt",
                    "params:intersections",
                    "params:context",
                    "params:reachability.regions",
                ],
                outputs=["chunk_context", "context_report", "context_metrics"],
                name="join_chunk_context_node",
            ),
            Node(
                summarise,
                inputs=[
                    "ingest_report",
                    "quarantine",
                    "filter_report",
                    "chunking_report",
                    "split_report",
                ],
                outputs=["data_processing_report", "data_processing_metrics"],
                name="summarise_data_node",
            ),
        ]
    )
