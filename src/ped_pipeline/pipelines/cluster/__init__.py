"""cluster: behaviour clusters of the raw-feature and transformer spaces and their indexes."""

from .pipeline import create_pipeline

__all__ = ["create_pipeline"]
