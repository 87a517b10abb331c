"""The ``learned_centre`` method: the physics bound's box (its generators: the same a_max, X₀ and
frame) centred on p₀ + a learned forecast of each step's displacement instead of p₀ + v₀·t
(docs/method.md, "Learned centre"). Like the physics bound it is the engine's own: one fold's
sets are computed for all its instances at once.

The forecast (:func:`ped_pipeline.forecast.fit_forecast`) is fitted per fold on the fold's history
bank: each full chunk and the ``steps`` rows that followed it (the bank's continuation), so it never
sees an evaluated track (the bank holds none) nor a sample after p₀ of the scored instance (its
features are the observed chunk's positions).
"""

from __future__ import annotations

import logging

import numpy as np

from ped_pipeline.forecast import Forecast, fit_forecast
from ped_pipeline.reachability import ReachabilityOptions

from .context import InstanceInfo
from .history import HistoryBank
from .physics import fold_bounds
from .settings import SelectionSettings

logger = logging.getLogger(__name__)


def bank_forecast(
    bank: HistoryBank, steps: int, settings: SelectionSettings, dt: float
) -> Forecast:
    """The fold's forecast, fitted on the bank's chunks that have ``steps`` rows after them."""
    if steps > bank.continuation.shape[1] - 1:
        raise ValueError(
            f"learned_centre forecasts at most {bank.continuation.shape[1] - 1} steps (the rows "
            f"after a history chunk), reachability.steps is {steps}: leave learned_centre out "
            "of reachability.methods, or make chunking.chunk_length longer than the horizon"
        )
    use = np.flatnonzero(bank.has_continuation)
    forecast = fit_forecast(
        bank.matched[use, :, :2],
        bank.continuation[use, 1 : steps + 1, :2],
        settings.learned_centre,
        dt,
    )
    logger.info(
        "learned_centre: forecast fitted on %d of %d history chunks (%d without %d rows after)",
        forecast.fitted_on,
        len(bank),
        len(bank) - len(use),
        steps,
    )
    return forecast


def learned_paths(infos: list[InstanceInfo], forecast: Forecast) -> np.ndarray:
    """The forecast displacement (N, S, 2) from p₀ of each instance, from its observed chunk."""
    if not infos:
        return np.zeros((0, forecast.steps, 2))
    return forecast.predict(np.stack([info.past[:, :2] for info in infos]))


def learned_bounds(
    infos: list[InstanceInfo],
    truth: np.ndarray,
    bank: HistoryBank,
    a_max: float,
    *,
    options: ReachabilityOptions,
    settings: SelectionSettings,
    keep_sets: bool,
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, list | None, np.ndarray]]:
    """The ``learned_centre`` sets of a fold's instances, as :func:`.physics.fold_bounds` gives
    the physics bound's (area, inclusion, gauge, R₀ … R_S or None, centre error per instance)."""
    forecast = bank_forecast(bank, truth.shape[1], settings, options.dt)
    paths = learned_paths(infos, forecast)
    return fold_bounds(infos, truth, a_max, options, settings, keep_sets=keep_sets, paths=paths)
