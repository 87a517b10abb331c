"""The run summary, run names and MLflow parameters, from hand-made records (no Kedro session)."""

from __future__ import annotations

import logging

from ped_pipeline.errors import UserError
from ped_pipeline.hooks.mlflow_runs import flatten, mlflow_params, run_name
from ped_pipeline.hooks.summary import RULE, RunRecord, reason, summary_lines
from ped_pipeline.logs import DatasetMessagesAtDebug, LibraryWarningsFilter

REACHABILITY = {
    "instances": 20,
    "methods": {
        "baseline": {"inclusion_1s": 0.9, "inclusion_4.8s": 0.8, "mean_final_area": 100.25},
        "transformer_clusters": {"inclusion_4.8s": 0.4, "mean_final_area": 58.0},
    },
}
DATA_REPORT = {
    "ingest": {"rows_in": 15, "recordings": ["a", "b"]},
    "quarantine": {"entries": 3, "by_reason": {"nan_position": 3}},
    "dropped_tracks": {"a/P1": {"rows": 1, "reason": "stationary"}},
    "chunking": {"chunks": 7, "tracks": 4},
    "split": {"tracks": {"train": 2, "validation": 1, "test": 1}},
}


def _record(**saved) -> RunRecord:
    return RunRecord(
        env="sind",
        pipelines=["data_processing", "reachability"],
        run_id="abc123",
        run_name="sind · data_processing+reachability",
        experiment_id="7",
        tracking_uri="sqlite:///mlflow.db",
        saved=saved,
        files={"table_i_markdown": "data/08_reporting/table_i.md", "f": "data/08_reporting/x.png"},
    )


def test_summary_names_what_ran_its_numbers_and_where_they_are():
    lines = summary_lines(
        _record(reachability_summary=REACHABILITY, data_processing_report=DATA_REPORT)
    )
    text = "\n".join(lines)
    assert lines[0] == lines[-1] == RULE
    assert "run finished: pipelines data_processing, reachability (environment sind)" in text
    assert "MLflow run: sind · data_processing+reachability (id abc123, experiment 7)" in text
    assert "15 rows from 2 recordings; 3 rows quarantined (nan_position: 3)" in text
    assert "1 tracks dropped" in text and "7 chunks of 4 tracks" in text
    baseline = next(line for line in lines if "Baseline" in line)  # the display label
    assert "inclusion at 4.8s" in baseline and "80.0 %" in baseline and "100.2 m²" in baseline
    assert "Table I: data/08_reporting/table_i.md" in text
    assert "figures: data/08_reporting/x.png" in text
    assert "mlflow ui --backend-store-uri sqlite:///mlflow.db" in text
    assert "#/experiments/7/runs/abc123?workflowType=machine_learning" in text


def test_evaluation_summary_is_preferred_and_the_learning_check_is_reported():
    evaluation = {"instances": 5, "methods": {"labeling": {"inclusion_4.8s": 1.0}}}
    check = {
        "model_mse": 0.1,
        "interpolation_mse": 0.2,
        "chunk_mean_mse": 0.5,
        "model_beats_interpolation": True,
    }
    text = "\n".join(
        summary_lines(
            _record(
                reachability_summary=REACHABILITY,
                evaluation_summary=evaluation,
                learning_check_report=check,
            )
        )
    )
    assert "over 5 instances" in text and "baseline" not in text
    assert "model 0.1, linear interpolation 0.2, chunk mean 0.5: the model beats" in text


def test_a_failed_run_ends_with_its_one_line_reason():
    record = _record()
    record.failed_node = "ingest_node"
    lines = summary_lines(record, ValueError("bad value\nsecond line"))
    assert lines[1].startswith("run failed: pipelines")
    assert lines[-2] == "run failed in node ingest_node: ValueError: bad value"
    assert reason(UserError("raw_dir 'x' does not exist: give --params=raw_dir=...")) == (
        "raw_dir 'x' does not exist: give --params=raw_dir=..."
    )


def test_run_name_says_environment_pipelines_selection_and_overrides():
    assert (
        run_name("sind", ["__default__"], {"evaluation": {"cv_folds": 10}})
        == "sind · __default__ · evaluation.cv_folds=10"
    )
    name = run_name("local", ["a", "b"], {"x": 1}, {"tags": ["t1", "t2"], "node_names": ()})
    assert name == "local · a+b · tags=t1,t2 · x=1"
    assert len(run_name("e", ["p"], {f"k{i}": "v" * 20 for i in range(20)})) == 200


def test_mlflow_params_flatten_like_kedro_mlflow():
    params = {"train": {"model": {"d_model": 32}, "lr": 0.001, "ids": [1, 2]}, "empty": {}}
    assert flatten(params) == {
        "train.model.d_model": 32,
        "train.lr": 0.001,
        "train.ids": [1, 2],
        "empty": {},
    }
    logged = mlflow_params({"a b(c)": "x" * 7000})
    assert list(logged) == ["a b_c_"] and len(logged["a b_c_"]) == 6000


def _record_of(name: str, message: str, level: int = logging.INFO) -> logging.LogRecord:
    return logging.LogRecord(name, level, __file__, 1, message, (), None)


def test_dataset_messages_go_to_debug_and_library_warnings_are_dropped():
    record = _record_of("kedro.io.data_catalog", "Loading data from %s (%s)...")
    logging.getLogger("kedro.io.data_catalog").setLevel(logging.INFO)
    assert DatasetMessagesAtDebug().filter(record) is False and record.levelname == "DEBUG"
    other = _record_of("kedro.io.data_catalog", "Confirming dataset 'x'")
    assert DatasetMessagesAtDebug().filter(other) is True and other.levelno == logging.INFO
    mlflow_warning = (
        "/x/site-packages/mlflow/pyfunc/utils/data_validation.py:187: UserWarning: "
        "\x1b[33mAdd type hints to the `predict` method to enable data validation"
    )
    assert LibraryWarningsFilter().filter(_record_of("py.warnings", mlflow_warning)) is False
    ours = "/x/ped_pipeline/encoder/train.py:3: UserWarning: Add type hints to the `predict`"
    assert LibraryWarningsFilter().filter(_record_of("py.warnings", ours)) is True


def test_the_summary_leads_with_equal_coverage_beside_the_box_and_names_the_default():
    import pandas as pd

    calibration = pd.DataFrame(
        [
            {
                "method": m,
                "level": q,
                "step": k,
                "coverage": 0.95,
                "mean_area": area * (k / 48),
                "area_ratio_to_physics": area / 40.0,
                "area_ratio_low": 0.5,
                "area_ratio_high": 1.5,
            }
            for m, area in (("physics", 40.0), ("raw_clusters", 30.0))
            for q in (0.9, 0.95)
            for k in (1, 48)
        ]
    )
    default = pd.DataFrame(
        [
            {
                "method": "raw_clusters",
                "level": 0.95,
                "mean_area": 28.0,
                "ratio_to_box": 0.7,
                "default": True,
            },
            {
                "method": "physics",
                "level": 0.95,
                "mean_area": 40.0,
                "ratio_to_box": 1.0,
                "default": False,
            },
        ]
    )
    lines = summary_lines(
        _record(
            reachability_summary=REACHABILITY,
            calibration_summary=calibration,
            default_method_table=default,
        )
    )
    text = "\n".join(lines)
    first = next(i for i, line in enumerate(lines) if line.startswith("calibrated to 95 %"))
    assert first < next(i for i, line in enumerate(lines) if "uncalibrated reachable" in line)
    raw = next(line for line in lines if "Non-encoded" in line or "raw" in line.lower())
    assert "30.0 m²" in raw and "0.75 × the box [0.50, 1.50]" in raw
    assert "default answer: raw_clusters at 95 %" in text and "0.70 × the box" in text
