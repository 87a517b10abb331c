"""method_resources: what the methods need, assembled once into one in-memory input."""

from .pipeline import create_pipeline

__all__ = ["create_pipeline"]
