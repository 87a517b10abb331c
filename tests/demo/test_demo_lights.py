"""The demo's signal plan and its table in SinD's traffic-light format."""

from __future__ import annotations

import numpy as np
import pytest

from ped_pipeline.demo import SignalPlan
from ped_pipeline.demo.lights import GREEN, PEDESTRIAN_LIGHTS, RED, VEHICLE_LIGHTS, YELLOW


def state_at(table, column: str, frames: np.ndarray) -> np.ndarray:
    """Light state at ``frames`` from a change table (one row per change)."""
    changes = table["RawFrameID"].to_numpy() // 3
    return table[column].to_numpy()[np.searchsorted(changes, frames, side="right") - 1]


def test_table_is_sind_format_and_matches_the_plan():
    plan = SignalPlan()
    table = plan.table(3000, offset=123)
    assert list(table.columns) == [
        "RawFrameID",
        "timestamp(ms)",
        *VEHICLE_LIGHTS,
        *PEDESTRIAN_LIGHTS,
    ]
    assert (table["RawFrameID"] % 3 == 0).all() and table["RawFrameID"].iloc[0] == 0
    assert np.allclose(table["timestamp(ms)"], table["RawFrameID"] / 3 * 100.1001)
    lights = table[[*VEHICLE_LIGHTS, *PEDESTRIAN_LIGHTS]].to_numpy()
    assert set(np.unique(lights)) <= {RED, GREEN, YELLOW}
    assert (np.diff(lights, axis=0) != 0).any(axis=1).all()  # every row after the first is a change
    frames = np.arange(3000)
    expected = plan.states(frames, 123)
    for column in expected.columns:
        assert (state_at(table, column, frames) == expected[column].to_numpy()).all(), column


def test_conflicting_movements_never_share_a_green():
    plan = SignalPlan()
    states = plan.states(np.arange(2 * plan.frames["cycle"]), offset=0)
    ns, ew = states["Vehicle Traffic light NS"], states["Vehicle Traffic light EW"]
    assert not ((ns != RED) & (ew != RED)).any()
    # Pedestrians on the N/S crosswalks cross the N/S roads: never green with north–south traffic.
    for arm in ("N", "S"):
        assert not ((states[f"Pedestrian Traffic light {arm}"] == GREEN) & (ns != RED)).any()
    for arm in ("E", "W"):
        assert not ((states[f"Pedestrian Traffic light {arm}"] == GREEN) & (ew != RED)).any()
    green_share = (states["Pedestrian Traffic light N"] == GREEN).mean()
    assert green_share == pytest.approx(18.0 / 60.0, abs=0.01)


def test_green_starts_fall_in_the_asked_window():
    plan = SignalPlan()
    arm = np.array([0, 1, 2, 3] * 25)
    start = plan.green_starts(
        arm, np.full(100, 40), np.full(100, 1000), np.full(100, 4000), np.linspace(0, 0.999, 100)
    )
    assert ((start >= 1000) & (start <= 4000)).all()
    assert (plan.pedestrian_state(arm, start, 40) == GREEN).all()
    assert (plan.pedestrian_state(arm, start - 1, 40) == RED).all()


def test_plan_rejects_an_impossible_cycle():
    with pytest.raises(ValueError, match="pedestrian green"):
        SignalPlan(pedestrian_green_s=28.0)
