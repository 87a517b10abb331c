"""The context node on the SinD sample (every light file of it) and on the demo's own lights and map."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from conftest import PROJECT_ROOT, project_parameters

from ped_pipeline.pipelines.data_processing.nodes import join_chunk_context
from ped_pipeline.trajectories.context import UNKNOWN

STATE_NAMES = {0: "red", 1: "green", 3: "yellow"}


def context_of(chunks: pd.DataFrame, params: dict, raw_dir) -> tuple[pd.DataFrame, dict, dict]:
    return join_chunk_context(
        chunks,
        str(raw_dir),
        params["dt"],
        params["intersections"],
        params["context"],
        params["reachability"]["regions"],
    )


def expected_states(table: pd.DataFrame, lights: list[str], t0: np.ndarray) -> np.ndarray:
    """The state at each t0 straight from the light file: the last row at or before it by
    timestamp(ms) (pandas' as-of merge), the lights' common code, unknown before the first row."""
    rows = pd.DataFrame({"t0_ms": t0 * 1000, "order": np.arange(len(t0))}).sort_values("t0_ms")
    merged = pd.merge_asof(
        rows, table.sort_values("timestamp(ms)"), left_on="t0_ms", right_on="timestamp(ms)"
    ).sort_values("order")
    codes = merged[lights].to_numpy()
    agree = (codes == codes[:, :1]).all(axis=1) & ~np.isnan(codes[:, 0])
    names = [STATE_NAMES.get(c, UNKNOWN) if ok else UNKNOWN for c, ok in zip(codes[:, 0], agree)]
    return np.array(names, dtype=object)


@pytest.fixture(scope="module")
def sind_context(sind_in_process, sind_root, monkeypatch_module):
    params = project_parameters("sind", {"raw_dir": str(sind_root)})
    monkeypatch_module.chdir(PROJECT_ROOT)  # regions files are relative to the project
    return (*context_of(sind_in_process.chunks, params, sind_root), params)


@pytest.fixture(scope="module")
def monkeypatch_module():
    with pytest.MonkeyPatch.context() as patch:
        yield patch


def test_every_light_file_of_the_sample_joins_by_timestamp(
    sind_context, sind_in_process, sind_root
):
    table, report, metrics, params = sind_context
    chunks = sind_in_process.chunks
    assert len(table) == chunks["chunk_id"].nunique() and table["chunk_id"].is_unique
    light_files = {
        "Changchun/changchun_pudong_507_009": "Changchun/changchun_pudong_507_009/Traffic_Lights.csv",
        "Chongqing/6_22_NR_1": "Chongqing/6_22_NR_1/TrafficLight_06_22_NR1_add_plight.csv",
        **{
            f"Tianjin/scenarios/{s}": "Tianjin/8_02_1/TrafficLight_8_2_1.csv"
            for s in ("cross_illegal", "cross_now", "not_cross")
        },
    }
    assert sorted(report["light_files"]) == sorted(light_files)
    for recording, file in light_files.items():
        assert report["light_files"][recording].startswith(file)
        lights = pd.read_csv(sind_root / file)
        mine = table[(table["recording"] == recording) & (table["crosswalk_arm"] != UNKNOWN)]
        assert len(mine) > 0, recording
        signals = params["context"]["signals"][mine["intersection"].iloc[0]]
        for arm, rows in mine.groupby("crosswalk_arm"):
            expected = expected_states(lights, list(signals[arm]), rows["t0"].to_numpy())
            assert list(rows["signal_state"]) == list(expected), (recording, arm)
        assert (mine["signal_state"] != UNKNOWN).mean() > 0.9, recording
    # every chunk counted once in the signal metrics (the count itself is data_processing's)
    assert sum(m["value"] for k, m in metrics.items() if k.startswith("signal_")) == len(table)
    assert sum(report["signal_state"].values()) == len(table)


def test_pedestrians_walk_on_the_crosswalks_green_with_the_timestamp_key(
    sind_in_process, sind_root, monkeypatch_module
):
    """The key's evidence, on chunks: walkers on a crosswalk at t₀ meet its green far more
    often with ``timestamp(ms)`` than with ``RawFrameID`` / 3 (docs/data.md, "Context")."""
    monkeypatch_module.chdir(PROJECT_ROOT)
    share = {}
    for key in ("timestamp", "raw_frame"):
        runtime = {"raw_dir": str(sind_root), "context": {"time_key": key}}
        params = project_parameters("sind", runtime)
        table, _, _ = context_of(sind_in_process.chunks, params, sind_root)
        walking = table[(table["region"] == "crosswalk") & (table["motion"] == "walking")]
        for city in ("Changchun", "Chongqing"):
            mine = walking[walking["intersection"] == city]
            share[key, city] = (mine["signal_state"] == "green").mean()
    for city in ("Changchun", "Chongqing"):
        assert share["timestamp", city] > share["raw_frame", city] + 0.25, share


def test_demo_context_from_its_own_lights_and_map(tmp_path_factory):
    """The demo's recordings, lights and regions written as demo_data writes them; crossers on
    green meet green (or its flashing end) on the crosswalk, crossers on red meet red."""
    from conftest import SMALL_DEMO, data_processing_in_process, runtime_params

    from ped_pipeline.datasets.recordings import RecordingsDataset
    from ped_pipeline.demo import DemoConfig, generate_demo
    from ped_pipeline.pipelines.demo_data.nodes import KEDRO_ONLY, demo_recordings

    params = project_parameters("base", runtime_params(SMALL_DEMO))
    demo = generate_demo(
        DemoConfig.from_params({k: v for k, v in params["demo"].items() if k not in KEDRO_ONLY})
    )
    raw = tmp_path_factory.mktemp("demo") / "01_raw" / "demo"
    RecordingsDataset(str(raw)).save(demo_recordings(demo.tracks, str(raw), str(raw)))
    for recording, lights in demo.traffic_lights.items():
        lights.to_csv(raw / recording / "Traffic_Lights.csv", index=False)
    (raw / "Demo" / "regions.geojson").write_text(json.dumps(demo.regions))
    chunks = data_processing_in_process(raw, params).chunks
    table, report, _ = context_of(chunks, params, raw)
    assert len(table) == chunks["chunk_id"].nunique()
    assert report["maps"] == ["Demo"] and len(report["light_files"]) == len(demo.traffic_lights)
    behaviour = demo.pedestrians.set_index("track_id")["behaviour"]
    crossing = table[(table["region"] == "crosswalk") & (table["motion"] == "walking")]
    of = behaviour.reindex(crossing["track_id"]).to_numpy()
    green = crossing.loc[of == "cross_green", "signal_state"]
    red = crossing.loc[of == "cross_red", "signal_state"]
    assert len(green) >= 5 and len(red) >= 5
    assert green.isin(["green", "yellow"]).mean() > 0.9
    assert (red == "red").mean() > 0.9
