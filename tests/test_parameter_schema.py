"""The parameter schema (``ped_pipeline.schema``) and conf/base list the same keys; the pre-run
check's value messages and deprecated keys, without a Kedro session."""

from __future__ import annotations

from pathlib import Path

import pytest
from kedro.config import OmegaConfigLoader

from ped_pipeline.hooks.parameters import merge_keys, read_tree, value_problems, warn_deprecated
from ped_pipeline.schema import DEPRECATED, Parameters, free_form_paths, known_keys

ROOT = Path(__file__).resolve().parents[1]
FREE_FORM = set(free_form_paths())


def key_paths(tree: dict, prefix: str = "") -> set[str]:
    """Every leaf key path of ``tree``; a free-form mapping counts as one leaf."""
    paths = set()
    for name, value in tree.items():
        path = f"{prefix}{name}"
        if isinstance(value, dict) and path not in FREE_FORM:
            paths |= key_paths(value, f"{path}.")
        else:
            paths.add(path)
    return paths


def base_parameters(resolve: bool) -> dict:
    if resolve:
        loader = OmegaConfigLoader(str(ROOT / "conf"), base_env="base", default_run_env="local")
        return loader["parameters"]
    tree: dict = {}
    for path in sorted((ROOT / "conf" / "base").glob("parameters*.yml")):
        merge_keys(tree, read_tree(path))
    return tree


def test_conf_base_and_the_schema_list_the_same_keys():
    assert key_paths(base_parameters(resolve=False)) == key_paths(known_keys()) - set(DEPRECATED)


def test_conf_base_passes_the_schema_and_reachability_takes_dt_from_the_data():
    parameters = Parameters.model_validate(base_parameters(resolve=True))
    assert parameters.reachability.options.dt == parameters.dt == 0.1001
    derived = Parameters.model_validate({"dt": 0.04, "reachability": {}})
    assert derived.reachability.options.dt == 0.04
    alias = Parameters.model_validate({"dt": 0.04, "reachability": {"options": {"dt": 0.1}}})
    assert alias.reachability.options.dt == 0.1  # the deprecated key, when set, is used


def test_a_bad_value_is_one_line_naming_the_key_and_the_file():
    sources = [
        ("conf/base/parameters_reachability.yml", {"reachability": {"v0": "measured"}}),
        ("conf/local/parameters.yml", {"reachability": {"v0": "smoothed"}}),
        ("--params", {"train": {"max_epochs": "many"}}),
    ]
    problems = value_problems(
        {"reachability": {"v0": "smoothed"}, "train": {"max_epochs": "many"}}, sources
    )
    assert problems == [
        "train.max_epochs: Input should be a valid integer, unable to parse string as an "
        "integer, got 'many' (in --params)",
        "reachability.v0 must be one of ('measured', 'causal'), got 'smoothed' "
        "(in conf/local/parameters.yml)",
    ]
    assert all("\n" not in p for p in problems)


def test_a_deprecated_key_warns_naming_the_key_to_set():
    with pytest.warns(DeprecationWarning, match=r"train.model.max_len .*chunking.chunk_length"):
        warn_deprecated([("--params", {"train": {"model": {"max_len": 50}}})])
