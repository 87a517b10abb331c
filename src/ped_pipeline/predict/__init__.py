"""Use a trained run on new pedestrians: observed tracks in, reachable sets out (docs/predict.md).

No Kedro here: :mod:`.observed` checks and prepares the input, :mod:`.result` is the answer,
:mod:`.predictor` holds a run's fitted state and predicts, :mod:`.geojson` and :mod:`.plot` write
the answer out, :mod:`.bundle` is the predictor folder a run leaves, :mod:`.default_method` the
choice of the run's default method, :mod:`.settings` the ``predict`` parameters.
"""

from ped_pipeline.predict.geojson import sets_geojson, write_geojson
from ped_pipeline.predict.observed import (
    OBSERVED,
    Observed,
    PredictInputError,
    QuerySettings,
    as_observed,
    from_raw,
    from_samples,
    read_track_file,
)
from ped_pipeline.predict.result import (
    NO_CALIBRATION_TABLE,
    UNCALIBRATED,
    MethodPrediction,
    StepSet,
)

__all__ = [
    "DEFAULT_METHOD",
    "MODEL_NAME",
    "NO_CALIBRATION_TABLE",
    "OBSERVED",
    "UNCALIBRATED",
    "MethodPrediction",
    "Observed",
    "PredictInputError",
    "Predictor",
    "QuerySettings",
    "StepSet",
    "as_observed",
    "from_raw",
    "from_samples",
    "read_track_file",
    "sets_geojson",
    "write_geojson",
]


def __getattr__(name: str):
    # The predictor (torch, the fitted spaces) is imported when first asked for: reading and
    # checking tracks stays light.
    if name in ("DEFAULT_METHOD", "MODEL_NAME", "Predictor"):
        from ped_pipeline.predict import predictor

        return getattr(predictor, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
