"""Coverage per context group and Mondrian λ (ped_pipeline.evaluation.context_coverage) on
hand-made gauge tables: every expected value is derived here from sorted arrays."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from ped_pipeline.evaluation.calibration import CalibrationSettings
from ped_pipeline.evaluation.context_coverage import (
    GROUP,
    apply_mondrian,
    context_calibration,
    coverage_by_group,
    flagged,
    instance_groups,
    mondrian_lambdas,
)
from ped_pipeline.hooks.summary import context_flags

RNG = np.random.default_rng(7)


def gauges_of(ids, gauge, *, fold=0, steps=1, method="physics"):
    """A gauge table: instance i on its own track, ``gauge`` (n,) or (n, steps)."""
    gauge = np.asarray(gauge, dtype=float).reshape(len(ids), steps)
    folds = np.broadcast_to(np.asarray(fold), (len(ids),))
    return pd.DataFrame(
        {
            "instance_id": np.repeat(ids, steps),
            "track_id": np.repeat([i.split("#")[0] for i in ids], steps),
            "base_track": np.repeat([i.split("#")[0] for i in ids], steps),
            "fold": np.repeat(folds, steps).astype(np.int64),
            "method": method,
            "step": np.tile(np.arange(1, steps + 1), len(ids)),
            "gauge": gauge.ravel(),
            "area": 1.0,
        }
    )


def ids_of(prefix, n):
    return [f"{prefix}{i}#0" for i in range(n)]


def order_statistic(values, level):
    """⌈(n+1)q⌉-th smallest of ``values``, ∞ when that exceeds n (split conformal by hand)."""
    rank = math.ceil((len(values) + 1) * level - 1e-9)
    return np.inf if rank > len(values) else np.sort(values)[rank - 1]


def test_split_mondrian_lambda_is_the_order_statistic_of_its_group():
    big, small = ids_of("a", 19), ids_of("b", 5)
    g_big, g_small = RNG.exponential(1.0, (19, 2)), RNG.exponential(3.0, (5, 2))
    calibration = pd.concat(
        [gauges_of(big, g_big, steps=2), gauges_of(small, g_small, steps=2)], ignore_index=True
    )
    groups = pd.Series({**dict.fromkeys(big, "A"), **dict.fromkeys(small, "B")})
    test_ids = ["ta#0", "tb#0"]
    test = gauges_of(test_ids, [[0.5, 0.5], [0.5, 0.5]], steps=2)
    groups = pd.concat([groups, pd.Series({"ta#0": "A", "tb#0": "B"})])
    lam = mondrian_lambdas(test, groups, [0.9], calibration=calibration)
    everything = np.vstack([g_big, g_small])
    for k in (1, 2):
        a = lam[(lam[GROUP] == "A") & (lam["step"] == k)].iloc[0]
        # rank ⌈20·0.9⌉ = 18 of 19: the group's own 18th smallest
        assert a["lambda"] == order_statistic(g_big[:, k - 1], 0.9)
        assert a["lambda"] == np.sort(g_big[:, k - 1])[17]
        assert not a["fallback"]
        b = lam[(lam[GROUP] == "B") & (lam["step"] == k)].iloc[0]
        # rank ⌈6·0.9⌉ = 6 > 5 gauges: the pooled λ, the 23rd smallest of all 24
        assert b["fallback"]
        assert b["n"] == 5
        assert b["lambda"] == np.sort(everything[:, k - 1])[22]


def test_cross_mondrian_lambda_is_the_order_statistic_of_the_groups_other_folds():
    ids = ids_of("a", 30)
    gauge = RNG.exponential(1.0, 30)
    fold = np.arange(30) % 3
    table = gauges_of(ids, gauge, fold=fold)
    other = gauges_of(ids_of("b", 30), RNG.exponential(5.0, 30), fold=np.arange(30) % 3)
    both = pd.concat([table, other], ignore_index=True)
    groups = pd.Series({**dict.fromkeys(ids, "A"), **dict.fromkeys(ids_of("b", 30), "B")})
    lam = mondrian_lambdas(both, groups, [0.9])
    for f in range(3):
        row = lam[(lam[GROUP] == "A") & (lam["fold"] == str(f))].iloc[0]
        # 20 gauges of the group outside fold f: rank ⌈21·0.9⌉ = 19
        assert row["n"] == 20
        assert row["lambda"] == np.sort(gauge[fold != f])[18]
    all_row = lam[(lam[GROUP] == "A") & (lam["fold"] == "all")].iloc[0]
    assert all_row["lambda"] == np.sort(gauge)[27]  # ⌈31·0.9⌉ = 28


def test_a_group_without_calibration_gauges_takes_the_pooled_lambda():
    cal_ids = ids_of("a", 9)
    cal = gauges_of(cal_ids, np.arange(1.0, 10.0))
    test = gauges_of(["ta#0", "tc#0"], [8.5, 9.5])
    groups = pd.Series({**dict.fromkeys(cal_ids, "A"), "ta#0": "A", "tc#0": "C"})
    lam = mondrian_lambdas(test, groups, [0.8], calibration=cal)
    c = lam[lam[GROUP] == "C"].iloc[0]
    assert c["fallback"]
    assert c["n"] == 0
    assert c["lambda"] == 8.0  # pooled: rank ⌈10·0.8⌉ = 8 of 1 … 9
    rows = apply_mondrian(test, groups, lam, per_fold=False).set_index("instance_id")
    assert not rows.loc["ta#0", "covered"]  # 8.5 > 8
    assert not rows.loc["tc#0", "covered"]
    assert rows.loc["tc#0", "fallback"]
    assert not rows.loc["ta#0", "fallback"]
    assert rows.loc["ta#0", "calibrated_area"] == 64.0


def test_mondrian_corrects_a_group_the_pooled_lambda_undercovers():
    """Group A has gauges 1 … 40, group B 41 … 80; pooled λ at 90 % covers all of A and too
    little of B; per group each gets its own order statistic."""
    a_ids, b_ids = ids_of("a", 40), ids_of("b", 40)
    ga, gb = np.arange(1.0, 41.0), np.arange(41.0, 81.0)
    cal = pd.concat([gauges_of(a_ids, ga), gauges_of(b_ids, gb)], ignore_index=True)
    test = pd.concat(
        [gauges_of(ids_of("ta", 40), ga - 0.5), gauges_of(ids_of("tb", 40), gb - 0.5)],
        ignore_index=True,
    )
    groups = pd.Series(
        {
            **dict.fromkeys(a_ids + ids_of("ta", 40), "A"),
            **dict.fromkeys(b_ids + ids_of("tb", 40), "B"),
        }
    )
    lambdas = mondrian_lambdas(test, groups, [0.9], calibration=cal)
    lam = lambdas.set_index(GROUP)["lambda"]
    assert lam["A"] == 37.0  # ⌈41·0.9⌉ = 37th of 1 … 40
    assert lam["B"] == 77.0
    rows = apply_mondrian(test, groups, lambdas, per_fold=False)
    coverage = rows.groupby(GROUP)["covered"].mean()
    assert coverage["A"] == 37 / 40  # gauges 0.5 … 36.5 of 0.5 … 39.5
    assert coverage["B"] == 37 / 40


def test_coverage_per_group_on_a_hand_made_table():
    rows = pd.DataFrame(
        {
            GROUP: ["red/walking"] * 4 + ["green/standing"] * 2,
            "method": "physics",
            "level": 0.9,
            "step": 48,
            "base_track": ["t1", "t1", "t2", "t3", "t4", "t5"],
            "covered": [True, False, True, True, False, False],
            "calibrated_area": [1.0, 2.0, 3.0, 6.0, 4.0, 8.0],
        }
    )
    table = coverage_by_group(
        rows,
        "pooled",
        resamples=200,
        interval=0.9,
        seed=0,
        flag_min_instances=3,
        flag_shortfall=0.05,
    ).set_index(GROUP)
    red, green = table.loc["red/walking"], table.loc["green/standing"]
    assert red["instances"] == 4
    assert red["tracks"] == 3
    assert red["coverage"] == 0.75
    assert red["mean_area"] == 3.0
    assert red["coverage_low"] <= 0.75 <= red["coverage_high"]
    assert red["coverage_low"] < red["coverage_high"]  # t1 at 1/2 and t2, t3 at 1/1 vary
    assert red["flagged"]  # 4 ≥ 3 instances, 75 % < 90 % − 5
    assert green["coverage"] == 0.0
    assert green["coverage_low"] == green["coverage_high"] == 0.0
    assert not green["flagged"]  # only 2 instances


@pytest.mark.parametrize(
    ("instances", "coverage", "expected"),
    [
        (50, 0.849, True),  # 5.1 points under 90 %, 50 instances
        (50, 0.85, False),  # exactly 5 points: not more
        (49, 0.70, False),  # too few instances to flag
        (500, 0.86, False),
        (60, 0.93, False),  # above its level
    ],
)
def test_flag_rule(instances, coverage, expected):
    table = pd.DataFrame({"instances": [instances], "coverage": [coverage], "level": [0.9]})
    assert flagged(table, 50, 0.05).tolist() == [expected]


def test_instances_without_context_are_unknown_and_counted():
    context = pd.DataFrame(
        {
            "chunk_id": ["a#0", "b#0"],
            "signal_state": ["red", None],
            "motion": ["walking", "standing"],
        }
    )
    groups, counts = instance_groups(
        pd.Series(["a#0", "b#0", "c#0", "a#0"]), context, ["signal_state", "motion"]
    )
    assert groups.to_dict() == {
        "a#0": "red/walking",
        "b#0": "unknown/standing",
        "c#0": "unknown/unknown",
    }
    assert counts["instances"] == 3
    assert counts["without_context_row"] == 1
    assert counts["values"]["signal_state"] == {"red": 1, "unknown": 2}
    with pytest.raises(ValueError, match="region"):
        instance_groups(pd.Series(["a#0"]), context, ["region"])


def reachable_rows(ids, gauge, fold):
    """reachable_sets-like rows with one step's gauge and unit area."""
    return pd.DataFrame(
        {
            "instance_id": ids,
            "track_id": [i.split("#")[0] for i in ids],
            "fold": fold,
            "method": "physics",
            "gauge_per_step": [[g] for g in gauge],
            "area_per_step": [[1.0]] * len(ids),
        }
    )


def test_context_calibration_cross_conformal_pooled_and_mondrian_and_the_summary_flag():
    """60 red walkers with gauges 41 … 100 and 60 green walkers with 1 … 60, 3 folds: the pooled
    90 % λ covers too few red ones (flagged); Mondrian λ per signal state covers each group."""
    red, green = ids_of("r", 60), ids_of("g", 60)
    sets = pd.concat(
        [
            reachable_rows(red, np.arange(41.0, 101.0), np.arange(60) % 3),
            reachable_rows(green, np.arange(1.0, 61.0), np.arange(60) % 3),
        ],
        ignore_index=True,
    )
    context = pd.DataFrame(
        {
            "chunk_id": red + green,
            "signal_state": ["red"] * 60 + ["green"] * 60,
            "motion": "walking",
        }
    )
    settings = CalibrationSettings(levels=(0.9,), resamples=100, mondrian=("signal_state",))
    result = context_calibration(sets, context, settings, per_fold=True)
    table = result.table.set_index(["scheme", GROUP])
    pooled_red = table.loc[("pooled", "red/walking")]
    # by hand: fold f's pooled λ is the ⌈81·0.9⌉ = 73rd smallest of the other folds' 80 gauges
    all_gauges = np.r_[np.arange(41.0, 101.0), np.arange(1.0, 61.0)]
    fold = np.r_[np.arange(60) % 3, np.arange(60) % 3]
    lam = {f: np.sort(all_gauges[fold != f])[72] for f in range(3)}
    covered = all_gauges <= np.array([lam[f] for f in fold])
    assert pooled_red["coverage"] == covered[:60].mean()
    assert pooled_red["flagged"]
    mondrian_red = table.loc[("mondrian", "red/walking")]
    red_lam = {f: np.sort(np.arange(41.0, 101.0)[np.arange(60) % 3 != f])[36] for f in range(3)}
    red_covered = np.arange(41.0, 101.0) <= np.array([red_lam[f] for f in np.arange(60) % 3])
    assert mondrian_red["coverage"] == red_covered.mean()  # ⌈41·0.9⌉ = 37th of 40
    assert not mondrian_red["flagged"]
    assert not result.lambdas["fallback"].any()
    lines = context_flags(result.table)
    assert len(lines) == 2
    assert "pooled" in lines[1]
    assert "red/walking" in lines[1]
    assert result.metrics["mondrian.physics.red_walking.instances_90"]["value"] == 60.0


def test_without_mondrian_only_pooled_rows():
    ids = ids_of("r", 20)
    sets = reachable_rows(ids, np.arange(1.0, 21.0), np.arange(20) % 2)
    context = pd.DataFrame({"chunk_id": ids, "signal_state": "red", "motion": "walking"})
    result = context_calibration(sets, context, CalibrationSettings(resamples=50), per_fold=True)
    assert set(result.table["scheme"]) == {"pooled"}
    assert result.lambdas.empty
    assert context_flags(result.table) == [
        "context groups: none flagged (calibration_by_context: coverage per group)"
    ]


def test_context_calibration_split_conformal_takes_lambda_from_the_validation_rows():
    """Without CV: λ from the validation rows (gauges 1 … 19, one group), applied to the test
    rows; a test group absent from validation takes the pooled λ (fallback)."""
    val, test = ids_of("v", 19), ids_of("t", 4)
    validation = reachable_rows(val, np.arange(1.0, 20.0), 0)
    tested = reachable_rows(test, [17.5, 18.5, 1.0, 18.5], 0)
    context = pd.DataFrame(
        {
            "chunk_id": val + test,
            "signal_state": ["red"] * 21 + ["green"] * 2,
            "motion": "walking",
        }
    )
    settings = CalibrationSettings(levels=(0.9,), resamples=50, mondrian=("signal_state",))
    result = context_calibration(
        tested, context, settings, per_fold=False, calibration_sets=validation
    )
    table = result.table.set_index(["scheme", GROUP])
    # λ = the ⌈20·0.9⌉ = 18th of 1 … 19 = 18, pooled and for red (all validation rows are red)
    assert table.loc[("pooled", "red/walking"), "coverage"] == 0.5  # 17.5 in, 18.5 out
    assert table.loc[("pooled", "green/walking"), "coverage"] == 0.5  # 1.0 in, 18.5 out
    assert table.loc[("mondrian", "red/walking"), "coverage"] == 0.5
    assert table.loc[("mondrian", "green/walking"), "fallback"]
    assert not table.loc[("mondrian", "red/walking"), "fallback"]
    assert set(result.lambdas.loc[result.lambdas["fallback"], GROUP]) == {"green"}
    empty = context_calibration(
        tested, context, settings, per_fold=False, calibration_sets=validation.iloc[:0]
    )
    assert empty.table.empty
