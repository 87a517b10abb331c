"""The method table: methods are passed to the engine, not registered."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ped_pipeline.reachability import ReachabilityOptions
from ped_pipeline.selection.context import Method
from ped_pipeline.selection.engine import run_methods
from ped_pipeline.selection.fallback import Selection
from ped_pipeline.selection.instances import build_instances
from ped_pipeline.selection.methods import methods, select_all_history
from ped_pipeline.selection.settings import METHOD_NAMES, ReachabilityConfig, SelectionSettings
from ped_pipeline.trajectories import DT, chunk_tracks


def _walkers(n: int = 6, rows: int = 160) -> pd.DataFrame:
    """``n`` eastward walkers of ``rows`` samples at 1.2 m/s, 2 m apart, at intersection A."""
    t = np.arange(rows) * DT
    return pd.concat(
        [
            pd.DataFrame(
                {
                    "intersection": "A",
                    "recording": "A/r",
                    "track_id": f"A/r/P{i}",
                    "frame": np.arange(rows),
                    "t": t,
                    "x": 1.2 * t,
                    "y": 2.0 * i + 0.01 * np.sin(t + i),
                    "vx": 1.2,
                    "vy": 0.01 * np.cos(t + i),
                    "ax": 0.0,
                    "ay": -0.01 * np.sin(t + i),
                }
            )
            for i in range(n)
        ],
        ignore_index=True,
    )


def _run(table: dict[str, Method]) -> pd.DataFrame:
    tracks = _walkers()
    chunks, _ = chunk_tracks(tracks)
    split = pd.DataFrame(
        {"track_id": [f"A/r/P{i}" for i in range(6)], "split": ["train"] * 4 + ["test"] * 2}
    )
    settings = SelectionSettings(methods=("all_history", "physics"), n_jobs=1, progress=False)
    return run_methods(
        build_instances(tracks),
        chunks,
        split,
        None,
        settings=settings,
        options=ReachabilityOptions(),
        methods=table,
    )


def test_the_engine_runs_the_table_it_is_given():
    calls: list[str] = []

    def refuse(info, ctx) -> Selection:  # a stand-in that records what the engine asks
        calls.append(info.track_id)
        return Selection.none("no_data")

    served = _run(methods())
    refused = _run({**methods(), "all_history": Method(refuse)})
    ours = served[served["method"] == "all_history"]
    theirs = refused[refused["method"] == "all_history"]
    assert len(ours) == len(theirs) > 0 and set(ours["track_id"]) == {"A/r/P4", "A/r/P5"}
    assert (ours["status"] == "ok").all()  # every test instance gets the train tracks' history
    assert sorted(calls) == sorted(theirs["track_id"])  # the given selector answered each one
    assert theirs["status"].str.startswith("fallback_").all()
    assert (theirs["fallback_reason"] == "no_data").all()


def test_a_method_missing_from_the_table_is_an_error_naming_it():
    with pytest.raises(ValueError, match=r"methods \['all_history'\] are not in the method table"):
        _run({"baseline": Method(select_all_history)})


def test_the_table_has_every_known_method_without_any_import_side_effect():
    assert set(methods()) == set(METHOD_NAMES)
    assert all(callable(m.select) for m in methods().values())


def test_reachability_parameters_reject_unknown_keys_by_name():
    config = ReachabilityConfig.from_params({"methods": ["baseline"], "steps": 24})
    assert config.selection.steps == 24 and config.regions.sidewalk_width == 8.0
    assert config.options == ReachabilityOptions()
    for params, key in (
        ({"option": {}}, "option"),
        ({"options": {"dtt": 0.1}}, "dtt"),
        ({"regions": {"sidewalk": 3.0}}, "sidewalk"),
    ):
        with pytest.raises(ValueError, match=rf"unknown parameter reachability\S*{key}"):
            ReachabilityConfig.from_params(params)
