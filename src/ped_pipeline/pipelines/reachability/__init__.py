"""reachability: instances → per-method reachable sets (baseline, labeling, physics) → summary."""

from .pipeline import create_pipeline

__all__ = ["create_pipeline"]
