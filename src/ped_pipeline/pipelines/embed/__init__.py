"""embed pipeline: every chunk → its behaviour embedding with the trained encoder."""

from .pipeline import create_pipeline

__all__ = ["create_pipeline"]
