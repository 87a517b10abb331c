"""Nested leave-one-intersection-out selection (``scale.nested_selection``): the grid, the choice,
the default method from a hand-made gauge table, split conformal on the held-out intersection
with values worked out by hand, and that no held-out track reaches the selection."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from ped_pipeline.errors import UserError
from ped_pipeline.evaluation.inner_cv import calibrated_mean_areas
from ped_pipeline.predict.default_method import smallest_method
from ped_pipeline.scale.nested_selection import (
    SIND_GRID,
    HeldOutOutcome,
    NestedSelectionSettings,
    RunTables,
    candidate_grid,
    choose_candidate,
    held_out_intersections,
    held_out_report,
    nested_held_out,
    selection_and_scoring_tables,
)
from ped_pipeline.scale.search import TuneSettings
from ped_pipeline.selection.engine import plan_folds
from ped_pipeline.selection.instances import build_instances
from ped_pipeline.selection.settings import ReachabilityConfig, with_dt

ROOT = Path(__file__).resolve().parents[2]


def _yaml(name: str) -> dict:
    return yaml.safe_load((ROOT / f"conf/base/parameters_{name}.yml").read_text())[name]


def test_the_grid_is_every_combination_in_order_and_the_schema_default_is_conf_base():
    grid = candidate_grid({"a.x": [1, 2], "b.y": ["p", "q", "r"]})
    assert len(grid) == 6
    assert grid[0] == {"a.x": 1, "b.y": "p"} and grid[1] == {"a.x": 1, "b.y": "q"}
    assert grid[-1] == {"a.x": 2, "b.y": "r"}
    configured = NestedSelectionSettings.from_params(_yaml("nested_selection"))
    assert configured.grid == SIND_GRID == NestedSelectionSettings().grid
    assert len(candidate_grid(configured.grid)) == 2 * 2 * 3 * 3 * 2


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"grid": {}}, "grid is empty"),
        ({"grid": {"predict.level": [0.9]}}, "must start with one of"),
        ({"grid": {"cluster.hdbscan.min_samples": []}}, "non-empty list"),
        ({"levels": [0.95, 1.0]}, "must lie in (0, 1)"),
    ],
)
def test_a_bad_setting_stops_with_a_line_naming_it(params, message):
    with pytest.raises(UserError, match=message.replace("(", r"\(").replace(")", r"\)")):
        NestedSelectionSettings.from_params(params)


def test_the_smallest_objective_wins_the_first_of_equal_ones_and_nan_never():
    assert choose_candidate([3.0, math.nan, 1.0, 1.0, 2.0]) == 2
    assert choose_candidate([math.nan, 5.0]) == 1
    with pytest.raises(ValueError, match="none of the 2 candidates"):
        choose_candidate([math.nan, math.nan])


def _gauges(method: str, gauges, areas, *, prefix: str, folds=None) -> pd.DataFrame:
    """A one-step gauge table: instance i on its own track ``prefix/i``."""
    n = len(gauges)
    ids = [f"{prefix}/{i}" for i in range(n)]
    return pd.DataFrame(
        {
            "instance_id": [f"{t}#0" for t in ids],
            "track_id": ids,
            "base_track": ids,
            "fold": np.zeros(n, dtype=np.int64) if folds is None else np.asarray(folds),
            "method": method,
            "step": 1,
            "gauge": np.asarray(gauges, dtype=float),
            "area": np.asarray(areas, dtype=float),
        }
    )


def test_the_default_method_is_the_smallest_on_the_selection_data_the_box_unless_beaten():
    # Every method's gauges are 1.0 on all 30 selection instances (3 folds), so every λ is 1
    # and the calibrated mean area is the raw mean area: 8 (raw_clusters) < 10 (box) < 12.
    folds = np.repeat([0, 1, 2], 10)
    ones = np.ones(30)
    table = pd.concat(
        [
            _gauges("physics", ones, np.full(30, 10.0), prefix="s", folds=folds),
            _gauges("raw_clusters", ones, np.full(30, 8.0), prefix="s", folds=folds),
            _gauges("baseline", ones, np.full(30, 12.0), prefix="s", folds=folds),
        ]
    )
    areas = calibrated_mean_areas(table, [0.95])
    assert smallest_method(areas) == "raw_clusters"
    level = table.assign(area=np.where(table["method"] == "raw_clusters", 10.0, table["area"]))
    assert smallest_method(calibrated_mean_areas(level, [0.95])) == "physics"  # a tie: the box


def test_the_held_out_report_is_split_conformal_from_the_selection_gauges():
    # Selection (calibration) gauges 0.1 … 1.9 (19 instances): at 90 % λ = the ⌈20·0.9⌉ = 18th
    # smallest = 1.8. Held-out gauges 0.5, 1.0, 1.7, 1.9, 2.5: 3 of 5 inside (≤ 1.8).
    calibration_gauges = np.arange(1, 20) / 10
    held_gauges = [0.5, 1.0, 1.7, 1.9, 2.5]
    selection = pd.concat(
        [
            _gauges(m, calibration_gauges, np.ones(19), prefix="sel")
            for m in ("physics", "raw_clusters")
        ]
    )
    held_out = pd.concat(
        [
            _gauges("physics", held_gauges, np.full(5, 4.0), prefix="held"),
            _gauges("raw_clusters", held_gauges, np.full(5, 2.0), prefix="held"),
        ]
    )
    outcome = HeldOutOutcome(
        "B",
        pd.DataFrame(),
        {"evaluation.cluster_methods.n_clusters": 2},
        "raw_clusters",
        pd.DataFrame({"method": ["physics", "raw_clusters"], "mean_area": [10.0, 8.0]}),
        selection,
        held_out,
    )
    report = held_out_report(outcome, [0.90], resamples=50).set_index("method")
    lam = 1.8
    assert report.loc["raw_clusters", "coverage"] == pytest.approx(3 / 5)
    assert report.loc["raw_clusters", "mean_area"] == pytest.approx(lam**2 * 2.0)
    assert report.loc["physics", "mean_area"] == pytest.approx(lam**2 * 4.0)
    assert report.loc["raw_clusters", "ratio_to_box"] == pytest.approx(0.5)
    assert (
        report.loc["raw_clusters", "n"] == 5 and report.loc["raw_clusters", "calibration_n"] == 19
    )
    assert bool(report.loc["raw_clusters", "default"]) and not bool(
        report.loc["physics", "default"]
    )
    assert report.loc["raw_clusters", "chosen_setting"] == "n_clusters=2"
    assert report.loc["raw_clusters", "selection_mean_area"] == 8.0
    low, high = report.loc["raw_clusters", ["coverage_low", "coverage_high"]]
    assert low <= 3 / 5 <= high


def _three_intersections() -> RunTables:
    """Tracks of A, B, C in every split (C: test only), one chunk and one instance each."""
    rows = [
        (name, split, i)
        for name, splits in (("A", ("train", "validation", "test")), ("B", ("train", "test")))
        for split in splits
        for i in range(2)
    ] + [("C", "test", 0)]
    split = pd.DataFrame(
        {
            "track_id": [f"{n}/r/{s}{i}" for n, s, i in rows],
            "intersection": [n for n, _, _ in rows],
            "recording": [f"{n}/r" for n, _, _ in rows],
            "split": [s for _, s, _ in rows],
        }
    )
    chunks = pd.DataFrame(
        {"chunk_id": split["track_id"] + "#0", "track_id": split["track_id"], "x": 0.0}
    )
    instances = pd.DataFrame(
        {
            "instance_id": chunks["chunk_id"],
            "chunk_id": chunks["chunk_id"],
            "track_id": split["track_id"],
            "intersection": split["intersection"],
        }
    )
    labels = pd.DataFrame({"chunk_id": chunks["chunk_id"], "label": "not_cross"})
    return RunTables(chunks, split, instances, labels)


def test_no_held_out_track_reaches_the_selection_and_only_it_is_scored():
    tables = _three_intersections()
    selection, scoring = selection_and_scoring_tables(tables, "B")
    b_tracks = set(tables.track_split.loc[tables.track_split["intersection"] == "B", "track_id"])
    for table in (selection.chunks, selection.track_split, selection.instances):
        assert not set(table["track_id"]) & b_tracks
    assert not set(selection.chunk_labels["chunk_id"]) & {f"{t}#0" for t in b_tracks}
    # The selection: A's train + validation tracks only (not its test tracks, not C's).
    assert set(selection.track_split["track_id"]) == {
        "A/r/train0",
        "A/r/train1",
        "A/r/validation0",
        "A/r/validation1",
    }
    # The scoring plan (the engine's, no CV): B's tracks evaluated, history the selection's.
    settings = replace(ReachabilityConfig(), cv_folds=None, intersections=["B"])
    evaluated, plan = plan_folds(scoring.instances, scoring.track_split, settings)
    assert set(evaluated["track_id"]) == b_tracks
    ((history, calibration),) = plan.values()
    assert history == set(selection.track_split["track_id"])
    assert calibration == {"A/r/validation0", "A/r/validation1"}
    assert held_out_intersections(tables.track_split, None, ["A", "B"]) == ["A", "B"]
    with pytest.raises(UserError, match=r"names \['D'\]"):
        held_out_intersections(tables.track_split, ["D"], None)


@pytest.mark.integration
def test_changing_the_held_out_tracks_changes_nothing_the_selection_sees(demo_in_process):
    """The demo's tracks dealt to two intersections; the held-out one's chunks are then moved
    and sped up: every candidate's objective, the chosen setting and the selection gauges stay
    the same, while the held-out gauges change (so the change reached the scoring)."""
    demo = demo_in_process
    split = demo.track_split.copy()
    names = np.where(np.arange(len(split)) % 2 == 0, "north", "south")
    split["intersection"] = names
    where = dict(zip(split["track_id"], split["intersection"], strict=True))
    chunks = demo.chunks.assign(intersection=demo.chunks["track_id"].map(where))
    tracks = demo.tracks.assign(intersection=demo.tracks["track_id"].map(where))
    dt = yaml.safe_load((ROOT / "conf/base/parameters_data_processing.yml").read_text())["dt"]
    reachability = with_dt(_yaml("reachability"), dt)
    steps = ReachabilityConfig.from_params(reachability).selection.steps
    instances = build_instances(tracks, None, horizon=steps)
    base = {
        "train": _yaml("train"),
        "cluster": _yaml("cluster"),
        "reachability": reachability,
        "evaluation": _yaml("evaluation"),
    }
    tune = TuneSettings.from_params(
        {"objective": {"method": "raw_clusters", "coverage": 0.8, "inner_folds": 2}}
    )
    grid = {"evaluation.cluster_methods.n_clusters": [1, 2]}

    def run(chunk_table: pd.DataFrame) -> HeldOutOutcome:
        return nested_held_out(
            RunTables(chunk_table, split, instances, None),
            "south",
            base,
            grid,
            tune,
            methods=["raw_clusters", "physics"],
            default_rule=smallest_method,
        )

    south = chunks["intersection"] == "south"
    moved = chunks.copy()
    moved.loc[south, ["vx", "vy"]] *= 3.0
    moved.loc[south, "x"] += 50.0
    before, after = run(chunks), run(moved)
    pd.testing.assert_frame_equal(before.candidates, after.candidates)
    assert before.chosen == after.chosen
    pd.testing.assert_frame_equal(before.selection_gauges, after.selection_gauges)
    assert not before.held_out_gauges["gauge"].equals(after.held_out_gauges["gauge"])
