"""train pipeline: masking, normalisation, encoder training, learning check, training curve."""

from .pipeline import create_pipeline

__all__ = ["create_pipeline"]
