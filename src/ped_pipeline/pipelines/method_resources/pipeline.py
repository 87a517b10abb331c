"""method_resources: reachability_instances, the history bank, the cluster products and
``chunk_context`` →
``method_resources`` (memory only). The registry adds it, in the reachability namespace, to every
pipeline whose nodes read it (reachability, evaluation, tianjin_scenarios, predictor), so each
still runs alone."""

from kedro.pipeline import Node, Pipeline

from .nodes import add_chunk_context, assemble_method_resources

METHOD_RESOURCES = "method_resources"
WITHOUT_CONTEXT = "method_resources_without_context"


def create_pipeline(**kwargs) -> Pipeline:
    return Pipeline(
        [
            Node(
                assemble_method_resources,
                inputs={
                    name: name
                    for name in (
                        "reachability_instances",
                        "chunks",
                        "track_split",
                        "chunk_labels",
                        "embeddings",
                        "raw_feature_standardiser",
                        "raw_cluster_index",
                        "transformer_cluster_index",
                    )
                }
                | {
                    name: f"params:{name}"
                    for name in ("reachability", "cluster", "train", "evaluation", "dt")
                },
                outputs=WITHOUT_CONTEXT,
                name="assemble_method_resources_node",
            ),
            Node(
                add_chunk_context,
                inputs=[WITHOUT_CONTEXT, "chunk_context"],
                outputs=METHOD_RESOURCES,
                name="add_chunk_context_node",
            ),
        ]
    )
