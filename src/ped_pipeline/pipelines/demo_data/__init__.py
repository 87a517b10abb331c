"""demo_data pipeline: generate the embedded demo intersection and its ground truth."""

from .pipeline import create_pipeline

__all__ = ["create_pipeline"]
