"""The input anchor (``input_anchor: pedestrian``): history inputs u_i[k] − u_i[0] + v₀."""

from __future__ import annotations

import numpy as np
import pytest

from ped_pipeline.reachability import reachable_sets
from ped_pipeline.selection import history as history_module
from ped_pipeline.selection.history import HistoryBank, anchor_on_pedestrian, rotate_about_start

DT = 0.1001


def _chunks(rng: np.random.Generator, k: int = 4, length: int = 50) -> np.ndarray:
    """K random walks (x, y, vx, vy, ax, ay) with their own measured velocity columns."""
    steps = rng.normal(0.1, 0.03, size=(k, length - 1, 2))
    pos = np.concatenate([rng.normal(size=(k, 1, 2)), steps], axis=1).cumsum(axis=1)
    vel = rng.normal(1.0, 0.2, size=(k, length, 2))
    acc = rng.normal(size=(k, length, 2))
    return np.concatenate([pos, vel, acc], axis=2)


def test_finite_difference_inputs_are_re_anchored():
    rng = np.random.default_rng(0)
    history = _chunks(rng)
    v0 = np.array([0.7, -1.3])
    out = anchor_on_pedestrian(history, v0, input_definition="finite_difference", dt=DT)
    u = np.diff(history[:, :, :2], axis=1) / DT  # u_i[k], computed here
    u_new = np.diff(out[:, :, :2], axis=1) / DT
    np.testing.assert_allclose(u_new, u - u[:, :1] + v0, atol=1e-12)
    np.testing.assert_array_equal(out[:, 0, :2], history[:, 0, :2])  # row 0 stays (p₀ frame)
    np.testing.assert_array_equal(out[:, :, 4:], history[:, :, 4:])  # accelerations stay
    np.testing.assert_allclose(u_new[:, 0], np.broadcast_to(v0, (4, 2)), atol=1e-12)


def test_measured_inputs_are_re_anchored():
    rng = np.random.default_rng(1)
    history = _chunks(rng)
    v0 = np.array([-0.2, 0.4])
    out = anchor_on_pedestrian(history[..., :4], v0, input_definition="measured", dt=DT)
    v = history[:, :, 2:4]
    np.testing.assert_allclose(out[:, :, 2:4], v - v[:, :1] + v0, atol=1e-12)
    # Positions move with the same Galilean shift: row k by k·dt·(v₀ − v_i[0]).
    k = np.arange(50)[None, :, None] * DT
    np.testing.assert_allclose(out[:, :, :2], history[:, :, :2] + k * (v0 - v[:, :1]), atol=1e-12)
    with pytest.raises(ValueError, match="input_definition"):
        anchor_on_pedestrian(history, v0, input_definition="velocity", dt=DT)


def test_anchor_after_rotation_keeps_the_turned_differences():
    rng = np.random.default_rng(2)
    history = _chunks(rng, k=2)
    v0 = np.array([1.0, 0.5])
    turned = rotate_about_start(history, np.array([np.pi / 2, np.pi / 2]))
    out = anchor_on_pedestrian(turned, v0, input_definition="finite_difference", dt=DT)
    u = np.diff(history[:, :, :2], axis=1) / DT
    du = u - u[:, :1]
    expected = np.stack([-du[..., 1], du[..., 0]], axis=-1) + v0  # R(90°)·(u − u[0]) + v₀
    np.testing.assert_allclose(np.diff(out[:, :, :2], axis=1) / DT, expected, atol=1e-9)


def test_anchored_history_starts_the_sets_at_the_pedestrians_velocity():
    rng = np.random.default_rng(3)
    history = _chunks(rng, k=6)[..., :4]
    v0 = np.array([0.3, 1.1])
    p0 = np.array([2.0, -1.0])
    out = anchor_on_pedestrian(history, v0, input_definition="finite_difference", dt=DT)
    result = reachable_sets(out, p0, steps=5)
    # U_0 = ⟨mean_i(u_i[0] − u_i[0]) + v₀, 0⟩: the single point v₀.
    np.testing.assert_allclose(result.input_centers[0], v0, atol=1e-12)
    np.testing.assert_allclose(result.input_half_widths[0], 0.0, atol=1e-12)
    plain = reachable_sets(history, p0, steps=5)
    assert plain.input_half_widths[0].max() > 0.1  # without the anchor, the chunks' own spread


def test_one_compiled_rotation_and_anchor_serve_the_banks_histories():
    """``load_compiled`` loads the compiled rotation and anchor with the signature that a bank's
    turned read, a rotation of its output and the anchor call them with."""
    history_module.load_compiled()
    kernels = (history_module._rotated, history_module._anchored)
    loaded = [list(kernel.signatures) for kernel in kernels]
    bank = HistoryBank(  # x, y, vx, vy, ax, ay per row, as a bank holds its chunks
        *(np.array(["c"] * 12, dtype=object) for _ in range(3)),
        matched=_chunks(np.random.default_rng(3), k=12),
        continuation=_chunks(np.random.default_rng(4), k=12),
        has_continuation=np.ones(12, dtype=bool),
        lines=np.array([None] * 12, dtype=object),
        bounds=np.zeros((12, 4)),
    )
    turned, _ = bank.history(np.array([3, 1, 7]), "matched", np.array([0.3, np.nan, -1.0]))
    rotate_about_start(turned, np.zeros(3))
    for definition in ("finite_difference", "measured"):
        anchor_on_pedestrian(turned, np.array([1.0, 0.2]), input_definition=definition, dt=DT)
    assert [len(s) for s in loaded] == [1, 1]
    assert [list(kernel.signatures) for kernel in kernels] == loaded
