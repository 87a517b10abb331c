"""Project settings: config loader with environment variables and per-environment data roots."""

from omegaconf.resolvers import oc

from ped_pipeline.constants import RAW_TRACK_FILE
from ped_pipeline.hooks.data_root import DataRootHook
from ped_pipeline.hooks.inputs import InputsHook
from ped_pipeline.hooks.mlflow_runs import MlflowRunNameHook, MlflowRunRecordHook
from ped_pipeline.hooks.mlflow_store import MlflowStoreHook
from ped_pipeline.hooks.model_example import ModelInputExampleHook
from ped_pipeline.hooks.parameters import ParameterKeysHook
from ped_pipeline.hooks.provenance import ProvenanceHook
from ped_pipeline.hooks.run_status import RunStatusHook
from ped_pipeline.hooks.summary import RunSummaryHook
from ped_pipeline.hooks.user_errors import UserErrorHook
from ped_pipeline.logs import dataset_messages_at_debug, silence_library_warnings

# A quiet log (docs/runs.md "Logs"): before kedro-mlflow and the config loader are used.
silence_library_warnings()
dataset_messages_at_debug()

# docs/runs.md. Pluggy calls the last registered first: ParameterKeysHook checks the keys before
# MlflowStoreHook opens the store (both tryfirst, before kedro-mlflow's set-up).
HOOKS = (
    MlflowStoreHook(),
    ParameterKeysHook(),
    RunStatusHook(),
    ProvenanceHook(),
    UserErrorHook(),
    MlflowRunNameHook(),
    MlflowRunRecordHook(),
    RunSummaryHook(),
    ModelInputExampleHook(),  # tryfirst: before kedro-mlflow logs the model
    DataRootHook(),  # called after InputsHook, before kedro-mlflow opens the run
    InputsHook(),  # last registered, so first called: no run opens when an input is missing
)


def _raw_track_suffix(raw_format: str) -> str:
    if raw_format not in RAW_TRACK_FILE:
        raise ValueError(f"raw_format={raw_format!r}: expected one of {sorted(RAW_TRACK_FILE)}")
    return RAW_TRACK_FILE[raw_format]


CONFIG_LOADER_ARGS = {
    "base_env": "base",
    "default_run_env": "local",
    "custom_resolvers": {"oc.env": oc.env, "raw_track_suffix": _raw_track_suffix},
    "config_patterns": {"globals": ["globals*", "globals*/**"]},
    # An environment overrides single keys (split.test_recordings), not whole sections.
    "merge_strategy": {"parameters": "soft", "globals": "soft"},
}
