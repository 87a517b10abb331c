"""The JSON answer of many answers in one batched pass (``answers_as_dicts``), full and compact."""

import json

import numpy as np

from ped_pipeline.predict.result import (
    MethodPrediction,
    StepSet,
    StepSets,
    answers_as_dicts,
    step_sets,
)
from ped_pipeline.reachability import Zonotope
from ped_pipeline.reachability.data_driven import prepare_history, reachable_sets_batch


def answer(pedestrian: str, sets: list[Zonotope]) -> MethodPrediction:
    return MethodPrediction(
        pedestrian=pedestrian, intersection="X", method="physics", status="ok",
        fallback_reason=None, clusters=(), distance=None, k=0, T=0, level=0.95,
        calibration="calibrated to 0.95", fold="all",
        sets=tuple(StepSet(k, 0.1 * k, z) for k, z in enumerate(sets, start=1)),
    )  # fmt: skip


def test_full_and_compact_answers_carry_each_set_exactly() -> None:
    rng = np.random.default_rng(1)
    answers = [
        answer("a", [Zonotope(rng.normal(size=2), rng.normal(size=(2, q))) for q in (2, 5, 9)]),
        answer(
            "b", [Zonotope([1.0, 1.0]), Zonotope([0.0, 0.0], [[1.0, 2.0, 0.0], [0.0, 0.0, 3.0]])]
        ),
        answer("c", []),
    ]
    full = json.loads(json.dumps(answers_as_dicts(answers)))
    compact = answers_as_dicts(answers, vertices=False)
    for a, f, c in zip(answers, full, compact, strict=True):
        assert f["pedestrian"] == c["pedestrian"] == a.pedestrian
        assert len(f["sets"]) == len(c["sets"]) == len(a.sets)
        for s, fs, cs in zip(a.sets, f["sets"], c["sets"], strict=True):
            assert "vertices" not in cs
            assert fs["step"] == cs["step"] == s.step
            # padded to the batch's widest set: the same walk up to round-off
            np.testing.assert_allclose(fs["vertices"], s.zonotope.vertices(), atol=1e-12)
            np.testing.assert_array_equal(fs["generators"], s.zonotope.generators)
            np.testing.assert_array_equal(cs["center"], s.zonotope.center)
            # compact: the same set from its distinct directions (no two parallel)
            compact_set = Zonotope(cs["center"], np.reshape(cs["generators"], (2, -1)))
            # the same corners (the walk may start at another one)
            np.testing.assert_allclose(
                np.sort(compact_set.vertices(), 0), np.sort(s.zonotope.vertices(), 0), atol=1e-12
            )
            g = compact_set.generators
            cross = np.abs(g[0][:, None] * g[1][None, :] - g[1][:, None] * g[0][None, :])
            assert (cross[~np.eye(g.shape[1], dtype=bool)] > 1e-9).all()
            assert fs["area"] == cs["area"]
            np.testing.assert_allclose(cs["area"], s.zonotope.area(), rtol=1e-12, atol=1e-15)
    # one answer alone (MethodPrediction.to_dict) is the batch's entry
    assert answers[0].to_dict() == answers_as_dicts(answers)[0]
    assert answers[0].to_dict(vertices=False) == compact[0]


def test_sets_kept_as_arrays_answer_as_the_scaled_zonotopes() -> None:
    """An answer's sets read from a reachability result's arrays (``step_sets`` of the result)
    equal R_k scaled by λ_k one by one (``step_sets`` of its zonotopes), read singly, sliced and
    through the JSON answer, λ = ∞ included."""
    rng = np.random.default_rng(3)
    v = 1.2 + rng.normal(scale=0.1, size=(6, 50, 2))  # chunks of noisy walks, x, y, vx, vy
    history = np.concatenate([np.cumsum(0.1 * v, axis=1), v], axis=2)
    results = reachable_sets_batch(
        [prepare_history(history, 12)] * 2, np.array([[1.0, 2.0], [-3.0, 0.5]]), 12
    )
    lam = np.linspace(1.0, 2.0, 12)
    lam[-1] = np.inf
    for result in results:
        kept = step_sets(result, lam, 10, 0.1)
        one_by_one = step_sets(result.sets, lam, 10, 0.1)
        assert isinstance(kept, StepSets) and len(kept) == len(one_by_one) == 10
        assert kept[-1].step == 10 and [s.step for s in kept[2:4]] == [3, 4]
        for a, b in zip(kept, one_by_one, strict=True):
            assert (a.step, a.t) == (b.step, b.t)
            np.testing.assert_array_equal(a.zonotope.center, b.zonotope.center)
            np.testing.assert_array_equal(a.zonotope.generators, b.zonotope.generators)
            # λ_k scales each generator of the unscaled R_k
            raw = result.sets[a.step]
            np.testing.assert_allclose(a.zonotope.generators, lam[a.step - 1] * raw.generators)
    as_arrays = [answer_with("a", step_sets(r, lam, 12, 0.1)) for r in results]
    as_sets = [answer_with("a", step_sets(r.sets, lam, 12, 0.1)) for r in results]
    for vertices in (True, False):
        got = json.dumps(answers_as_dicts(as_arrays, vertices))
        assert got == json.dumps(answers_as_dicts(as_sets, vertices))
    assert not np.isfinite(answers_as_dicts(as_arrays)[0]["sets"][-1]["area"])


def answer_with(pedestrian: str, sets) -> MethodPrediction:
    return MethodPrediction(
        pedestrian=pedestrian, intersection="X", method="raw_clusters", status="ok",
        fallback_reason=None, clusters=(0,), distance=0.5, k=6, T=294, level=0.95,
        calibration="calibrated to 0.95", fold="all", sets=sets,
    )  # fmt: skip
