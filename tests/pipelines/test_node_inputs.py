"""No node of any registered pipeline takes more than eight data inputs (``params:`` aside):
what a node needs in bulk travels as one object (``method_resources``)."""

from ped_pipeline.pipeline_registry import register_pipelines

MAX_DATA_INPUTS = 8


def test_no_node_has_more_than_eight_data_inputs():
    crowded = {
        node.name: len(data)
        for pipeline in register_pipelines().values()
        for node in pipeline.nodes
        if len(data := [i for i in node.inputs if not i.startswith("params:")]) > MAX_DATA_INPUTS
    }
    assert crowded == {}


def test_every_pipeline_that_reads_method_resources_assembles_them():
    for name, pipeline in register_pipelines().items():
        if "method_resources" in pipeline.all_inputs():
            assert "method_resources" in pipeline.all_outputs(), name
