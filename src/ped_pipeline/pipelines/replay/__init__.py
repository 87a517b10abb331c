"""replay: a recording of the run's tracks replayed tick by tick through the run's predictor."""

from .pipeline import create_pipeline

__all__ = ["create_pipeline"]
