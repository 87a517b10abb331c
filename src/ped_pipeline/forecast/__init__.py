"""The learned centre: a forecast of each future step's displacement from the observed window
(docs/method.md, "Learned centre")."""

from ped_pipeline.forecast.model import Forecast, LearnedCentreSettings, fit_forecast

__all__ = ["Forecast", "LearnedCentreSettings", "fit_forecast"]
