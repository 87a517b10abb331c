"""The JSON answer of many answers in one batched pass (``answers_as_dicts``), full and compact."""

import json

import numpy as np

from ped_pipeline.predict.result import MethodPrediction, StepSet, answers_as_dicts
from ped_pipeline.reachability import Zonotope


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
