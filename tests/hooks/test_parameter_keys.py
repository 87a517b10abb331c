"""Unknown parameter keys (``--params``, an environment's files) stop the run with one line."""

from __future__ import annotations

from pathlib import Path

import pytest
from hook_runs import copy_project, kedro_in, runs, store_uri
from mlflow.tracking import MlflowClient

from ped_pipeline.hooks.parameters import check_keys, unknown_keys

KNOWN = {
    "raw_dir": "data/01_raw",
    "chunking": {"chunk_length": 50, "min_chunk_length": 2},
    "intersections": {},  # empty in base: free-form
    "cluster": {"hdbscan": {"min_cluster_size": 5}, "seed": 42},
    "reachability": {"intersections": None},
}


def test_unknown_keys_name_the_closest_known_key():
    given = {
        "raw_dri": "x",
        "chunking": {"chunk_lenght": 5, "min_chunk_length": 1},
        "frobnicate": 1,
    }
    assert list(unknown_keys(given, KNOWN)) == [
        ("raw_dri", "raw_dir"),
        ("chunking.chunk_lenght", "chunking.chunk_length"),
        ("frobnicate", None),
    ]


def test_free_form_mappings_and_values_below_known_leaves_are_not_checked():
    given = {
        "intersections": {"Tianjin": {"map": "maps/tj.osm"}},  # empty mapping in base
        "cluster": {"hdbscan": {"max_cluster_size": 40}},  # FREE_FORM: sklearn's arguments
        "reachability": {"intersections": {"any": "shape"}},  # base leaf (null): a value
        "_template": {"anything": 1},  # Kedro's private interpolation keys
    }
    assert list(unknown_keys(given, KNOWN)) == []
    assert check_keys(KNOWN, [("--params", given)]) == []


@pytest.fixture
def project(tmp_path: Path) -> tuple[Path, str]:
    return copy_project(tmp_path / "project"), store_uri(tmp_path / "store")


def last_line(result) -> str:
    return result.stderr.strip().splitlines()[-1]


@pytest.mark.integration
def test_a_misspelled_params_key_is_refused_before_any_run(project):
    path, uri = project
    result = kedro_in(path, uri, "run", "--pipelines=data_processing", "--params=raw_dri=/x")
    assert result.returncode == 1
    assert last_line(result).startswith("Error: unknown parameter raw_dri: did you mean raw_dir?")
    assert "Traceback" not in result.stdout + result.stderr
    assert runs(MlflowClient(uri)) == []  # refused before kedro-mlflow opened a run


@pytest.mark.integration
def test_unknown_keys_of_an_environment_file_are_refused(project):
    path, uri = project
    (path / "conf" / "local" / "parameters.yml").write_text(
        "chunking:\n  chunk_lenght: 40\nsplitt:\n  seed: 1\n"
    )
    result = kedro_in(path, uri, "run", "--pipelines=data_processing")
    assert result.returncode == 1
    line = last_line(result)
    assert "unknown parameter chunking.chunk_lenght: did you mean chunking.chunk_length?" in line
    assert "(in conf/local/parameters.yml)" in line
    assert "unknown parameter splitt: did you mean split?" in line
