"""evaluation: reachable_sets → Table I, inclusion figures, scenario drawings; the Tianjin scenarios."""

from .pipeline import create_pipeline

__all__ = ["create_pipeline"]
