"""``predict``: the level of every answer and how the default method is chosen (docs/predict.md)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated

from pydantic import Field

from ped_pipeline.errors import UserError
from ped_pipeline.parameter_model import section

WHERE = "conf/base/parameters_predict.yml"


@section("predict", error=UserError)
class PredictSettings:
    """The ``predict:`` section."""

    level: Annotated[
        float,
        Field(
            description="coverage level of every answer of the predictor (Python, CLI, HTTP) "
            "unless the caller names another; one of calibration.levels"
        ),
    ] = 0.95
    inner_folds: Annotated[
        int,
        Field(
            description="folds by track of the inner cross-validation over the train + "
            "validation tracks that picks the default method (smallest calibrated area)"
        ),
    ] = 3

    def __post_init__(self) -> None:
        if not 0 < self.level < 1:
            raise UserError(f"{WHERE}: predict.level must lie in (0, 1), got {self.level}")
        if self.inner_folds < 2:
            raise UserError(f"{WHERE}: predict.inner_folds must be >= 2, got {self.inner_folds}")

    def check_level(self, levels: Sequence[float]) -> None:
        """``level`` is one of the calibration's ``levels`` (else no answer could be calibrated)."""
        if not any(math.isclose(self.level, float(q), abs_tol=1e-12) for q in levels):
            raise UserError(
                f"predict.level {self.level:g} is not one of calibration.levels "
                f"{[float(q) for q in levels]}: the predictor's answers could not be calibrated "
                "to it; add it to calibration.levels or choose one of them"
            )
