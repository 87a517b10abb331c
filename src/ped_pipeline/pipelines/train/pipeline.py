"""train: chunks + track_split → masks and normalisation → encoder_model → learning check, curve."""

from kedro.pipeline import Node, Pipeline

from .nodes import (
    check_learning,
    fit_normalisation,
    make_masking,
    plot_training_curve,
    split_chunks,
    train_model,
)


def create_pipeline(**kwargs) -> Pipeline:
    return Pipeline(
        [
            Node(
                split_chunks,
                inputs=["chunks", "track_split", "params:train.model"],
                outputs=["encoder_train_chunks", "encoder_validation_chunks"],
                name="split_encoder_chunks_node",
            ),
            Node(
                make_masking,
                inputs=["encoder_validation_chunks", "params:train"],
                outputs=["validation_masks", "masking_schedule"],
                name="make_masking_node",
            ),
            Node(
                fit_normalisation,
                inputs=["encoder_train_chunks", "params:train.normalisation"],
                outputs="encoder_normalisation",
                name="fit_normalisation_node",
            ),
            Node(
                train_model,
                inputs={
                    "train_chunks": "encoder_train_chunks",
                    "validation_chunks": "encoder_validation_chunks",
                    "validation_masks": "validation_masks",
                    "masking_schedule": "masking_schedule",
                    "normalisation": "encoder_normalisation",
                    "parameters": "params:train",
                },
                outputs=["encoder_model", "training_history", "training_metrics"],
                name="train_encoder_node",
            ),
            Node(
                check_learning,
                inputs=[
                    "encoder_model",
                    "encoder_validation_chunks",
                    "validation_masks",
                    "encoder_normalisation",
                    "params:train",
                ],
                outputs=["learning_check_report", "learning_check_metrics"],
                name="learning_check_node",
            ),
            Node(
                plot_training_curve,
                inputs="training_history",
                outputs="training_curve",
                name="plot_training_curve_node",
            ),
        ],
        tags=["training"],
    )
