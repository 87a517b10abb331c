"""The engine's reachability options (``v0``, ``physics.frame``, ``input_anchor``) on walkers whose
recorded velocity column (1.0 m/s) disagrees with their positions (1.2 m/s, diagonal)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from ped_pipeline.reachability import ReachabilityOptions
from ped_pipeline.reachability.zonotope import GAUGE_INSIDE_TOL
from ped_pipeline.selection.engine import run_methods
from ped_pipeline.selection.instances import build_instances, instance_arrays
from ped_pipeline.selection.methods import methods
from ped_pipeline.selection.physics import physics_gauge
from ped_pipeline.selection.settings import ReachabilityConfig, SelectionSettings
from ped_pipeline.trajectories import DT, chunk_tracks

DIRECTION = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4)])


def _walkers(n: int = 6, rows: int = 160) -> pd.DataFrame:
    """``n`` walkers at 1.2 m/s along 45°, 2 m apart; their vx, vy column says 1.0 m/s."""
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
                    "x": 1.2 * t * DIRECTION[0],
                    "y": 1.2 * t * DIRECTION[1] + 2.0 * i,
                    "vx": 1.0 * DIRECTION[0],
                    "vy": 1.0 * DIRECTION[1],
                    "ax": 0.0,
                    "ay": 0.0,
                }
            )
            for i in range(n)
        ],
        ignore_index=True,
    )


def _run(**options) -> tuple[pd.DataFrame, pd.DataFrame]:
    tracks = _walkers()
    chunks, _ = chunk_tracks(tracks)
    split = pd.DataFrame(
        {"track_id": [f"A/r/P{i}" for i in range(6)], "split": ["train"] * 4 + ["test"] * 2}
    )
    settings = SelectionSettings(
        methods=("all_history", "physics"), n_jobs=1, progress=False, **options
    )
    instances = build_instances(tracks)
    rows = run_methods(
        instances,
        chunks,
        split,
        None,
        settings=settings,
        options=ReachabilityOptions(),
        methods=methods(),
        keep_sets=True,
    )
    return rows, instances.set_index("instance_id").loc[rows["instance_id"].unique()]


@pytest.mark.parametrize(
    ("v0", "frame", "speed"),
    [("measured", "axis", 1.0), ("causal", "axis", 1.2), ("measured", "heading", 1.0)],
)
def test_the_physics_bound_uses_the_chosen_v0_and_frame(v0, frame, speed):
    rows, instances = _run(v0=v0, physics_frame=frame)
    phys = rows[rows["method"] == "physics"]
    p0, _, truth = instance_arrays(instances.reset_index())
    v = np.broadcast_to(speed * DIRECTION, p0.shape)  # causal: the positions' own 1.2 m/s
    heading = np.full(len(p0), math.pi / 4)
    expected, _ = physics_gauge(p0, v, truth, 0.5, dt=DT, frame=frame, heading=heading)
    assert np.allclose(np.stack(phys["gauge_per_step"].to_numpy()), expected, atol=1e-9)
    # the drawn sets are the gauged ones: R_48's centre is p0 + 4.8 s · v0
    centre = np.stack([s[48].center for s in phys["sets"]])
    assert np.allclose(centre, p0 + 48 * DT * v)


def test_the_heading_frame_turns_the_box():
    """The truth runs ahead of v₀ = 1.0 m/s along 45°: on the world axes both box axes share the
    offset, in the heading frame one axis carries all of it: the box's share of the gauge grows
    by √2, X₀'s (the same in both) dilutes that."""
    axis, _ = _run()
    heading, _ = _run(physics_frame="heading")
    g_axis = np.stack(axis.loc[axis["method"] == "physics", "gauge_per_step"].to_numpy())
    g_heading = np.stack(heading.loc[heading["method"] == "physics", "gauge_per_step"].to_numpy())
    ratio = g_heading[:, 30:] / g_axis[:, 30:]
    assert (ratio > 1.2).all() and (ratio < math.sqrt(2)).all()


@pytest.mark.parametrize(("anchor", "speed"), [("history", 1.2), ("pedestrian", 1.0)])
def test_input_anchor_moves_the_data_driven_sets_to_the_pedestrians_velocity(anchor, speed):
    """The history walks at 1.2 m/s; anchored on the pedestrian's measured 1.0 m/s, the sets'
    centres advance at 1.0 m/s instead."""
    rows, instances = _run(input_anchor=anchor)
    data = rows[rows["method"] == "all_history"]
    assert (data["status"] == "ok").all()
    p0 = instances[["p0_x", "p0_y"]].to_numpy()
    centre = np.stack([s[48].center for s in data["sets"]])
    assert np.allclose(centre, p0 + 48 * DT * speed * DIRECTION, atol=0.05)
    gauge = np.stack(data["gauge_per_step"].to_numpy())
    assert np.array_equal(gauge <= 1 + GAUGE_INSIDE_TOL, np.stack(data["inclusion_per_step"]))


def test_the_options_are_read_from_the_parameters_and_checked():
    config = ReachabilityConfig.from_params(
        {
            "input_anchor": "pedestrian",
            "v0": "causal",
            "v0_rows": 5,
            "physics": {"frame": "heading"},
        }
    )
    s = config.selection
    assert (s.input_anchor, s.v0, s.v0_rows, s.physics_frame) == (
        "pedestrian",
        "causal",
        5,
        "heading",
    )
    for params, match in (
        ({"input_anchor": "chunk"}, "input_anchor must be one of"),
        ({"v0": "smoothed"}, "v0 must be one of"),
        ({"physics": {"frame": "road"}}, "physics.frame must be one of"),
        ({"physics": {"frames": "axis"}}, "unknown parameter reachability.physics.frames"),
        ({"v0": "causal", "physics": {"a_max": "auto"}}, "a_max: auto calibrates with"),
    ):
        with pytest.raises(ValueError, match=match):
            ReachabilityConfig.from_params(params)
