"""Checks of parameter values shared by the ingest and chunking settings: one error type, naming the
parameter and where to set it."""

from __future__ import annotations

import math
from typing import Any

from ped_pipeline.errors import UserError


class SettingsError(UserError, ValueError):
    """A parameter with an impossible value, or one the data contradict: names the parameter."""


def positive_number(name: str, value: Any, unit: str = "") -> float:
    """``value`` as a float if it is a finite number > 0, else a :class:`SettingsError`."""
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise SettingsError(
            f"{name}={value!r} must be a positive number{f' ({unit})' if unit else ''}; "
            f"set it in conf/base/parameters_data_processing.yml or with --params={name}=<value>"
        )
    return float(value)


def positive_integer(name: str, value: Any) -> int:
    """``value`` if it is an integer ≥ 1, else a :class:`SettingsError`."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise SettingsError(
            f"{name}={value!r} must be an integer ≥ 1; "
            f"set it in conf/base/parameters_data_processing.yml or with --params={name}=<value>"
        )
    return value
