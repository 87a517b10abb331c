"""nested_selection pipeline: leave-one-intersection-out with the setting re-chosen on the other
intersections' train + validation tracks (docs/calibration.md)."""

from .pipeline import create_pipeline

__all__ = ["create_pipeline"]
