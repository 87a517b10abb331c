"""The tune core without Ray: the space's checks, the objective it implies, trial values written
into the parameters, the trials' data (never a test track) and the calibrated-area objective."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from ped_pipeline.errors import UserError
from ped_pipeline.scale.search import (
    TuneSettings,
    calibrated_area,
    check_space,
    in_space,
    nested,
    search_data,
    with_values,
)
from ped_pipeline.selection.instances import build_instances

ROOT = Path(__file__).resolve().parents[2]
BASE = {
    section: yaml.safe_load((ROOT / f"conf/base/parameters_{section}.yml").read_text())[section]
    for section in ("train", "cluster", "reachability", "evaluation", "tune")
}
PARAMS = {k: BASE[k] for k in ("train", "cluster", "reachability", "evaluation")}


@pytest.mark.parametrize(
    ("space", "message"),
    [
        (
            {"train.learning_rat": {"uniform": [0.1, 0.2]}},
            "'train.learning_rat' is not a parameter",
        ),
        ({"tune.num_samples": {"randint": [1, 3]}}, "is not a parameter"),
        ({"train": {"uniform": [0.1, 0.2]}}, "is not a parameter"),
        ({"train.learning_rate": {"normal": [0.1, 0.2]}}, "must be one of"),
        ({"train.learning_rate": {"uniform": [0.2, 0.1]}}, "low < high"),
        ({"train.learning_rate": {"loguniform": [0.0, 0.1]}}, "low > 0"),
        ({"train.model.n_heads": {"choice": []}}, "non-empty list"),
    ],
)
def test_a_bad_space_stops_with_a_line_naming_the_key(space, message):
    with pytest.raises(UserError, match=message) as error:
        check_space(space, PARAMS)
    assert "conf/base/parameters_tune.yml" in error.value.format_message()


def test_the_configured_space_is_valid_and_an_unknown_tune_key_is_refused():
    check_space(BASE["tune"]["space"], PARAMS)
    with pytest.raises(
        UserError, match="unknown parameter tune.samples: did you mean tune.num_samples"
    ):
        TuneSettings.from_params({**BASE["tune"], "samples": 3})
    with pytest.raises(UserError, match="tune.objective.method must be one of"):
        TuneSettings.from_params({**BASE["tune"], "objective": {"method": "nearest"}})


def test_the_space_decides_the_objective():
    train_only = TuneSettings.from_params(BASE["tune"])
    assert train_only.objective == "encoder_mse"
    wider = {**BASE["tune"]["space"], "cluster.hdbscan.min_samples": {"randint": [5, 30]}}
    assert TuneSettings.from_params({**BASE["tune"], "space": wider}).objective == "calibrated_area"


def test_trial_values_go_into_copies_of_the_parameters():
    values = {"train.model.dropout": 0.05, "cluster.hdbscan.min_samples": 12}
    params = with_values(PARAMS, values)
    assert params["train"]["model"]["dropout"] == 0.05
    assert params["cluster"]["hdbscan"]["min_samples"] == 12
    assert params["train"]["model"]["d_model"] == BASE["train"]["model"]["d_model"]
    assert BASE["train"]["model"]["dropout"] != 0.05  # the configured parameters untouched
    assert nested(values) == {
        "train": {"model": {"dropout": 0.05}},
        "cluster": {"hdbscan": {"min_samples": 12}},
    }
    space = {
        "train.model.dropout": {"uniform": [0.0, 0.1]},
        "train.masking.ratio": {"choice": [0.1]},
    }
    assert in_space(space, {"train.model.dropout": 0.1, "train.masking.ratio": 0.1})
    assert not in_space(space, {"train.model.dropout": 0.11, "train.masking.ratio": 0.1})


def test_the_calibrated_area_objective_sees_no_test_track(demo_in_process):
    split = demo_in_process.track_split
    test_tracks = set(split.loc[split["split"] == "test", "track_id"])
    assert test_tracks
    instances = build_instances(demo_in_process.tracks, None)
    data = search_data(demo_in_process.chunks, split, instances, BASE["train"], "calibrated_area")
    assert not set(data.training.track_id) & test_tracks
    assert not set(data.chunks["track_id"]) & test_tracks
    assert not set(data.instances["track_id"]) & test_tracks
    assert set(data.track_split["split"]) == {"train", "validation"}
    settings = TuneSettings.from_params(
        {**BASE["tune"], "objective": {"method": "raw_clusters", "coverage": 0.8, "inner_folds": 2}}
    )
    area = calibrated_area(PARAMS, data, settings)
    assert math.isfinite(area) and area > 0
