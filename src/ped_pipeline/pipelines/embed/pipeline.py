"""embed: encoder_model + encoder_normalisation + chunks → embeddings."""

from kedro.pipeline import Node, Pipeline

from .nodes import embed_all_chunks


def create_pipeline(**kwargs) -> Pipeline:
    return Pipeline(
        [
            Node(
                embed_all_chunks,
                inputs=["encoder_model", "encoder_normalisation", "chunks", "params:embed"],
                outputs="embeddings",
                name="embed_chunks_node",
            ),
        ],
        tags=["inference"],
    )
