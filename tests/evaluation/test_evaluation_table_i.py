"""Table I's instance rule and average rows on a hand-made results frame (known medians and ties)."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from ped_pipeline.evaluation.table_i import (
    ROW_CONDITIONED,
    conditioned_mean,
    median_instance,
    pick_instances,
    table_i,
    table_i_markdown,
)

# (intersection, chunk_id, label, baseline area, other method's area, other included)
CASES = [
    ("A", "A/r/a1#0", "cross_now", 1.0, 2.0, True),
    ("A", "A/r/a2#0", "cross_now", 2.0, 4.0, False),
    ("A", "A/r/a3#0", "cross_now", 3.0, 1500.0, True),  # ≥ 1000 m²: out of the paper's average
    ("A", "A/r/b2#0", "cross_illegal", 30.0, 6.0, True),  # even count: median 20, a tie
    ("A", "A/r/b1#0", "cross_illegal", 10.0, 8.0, True),
    ("A", "A/r/c3#0", "not_cross", 5.0, 1.0, True),  # c1 and c3 tie at the median 5
    ("A", "A/r/c1#0", "not_cross", 5.0, 3.0, True),
    ("A", "A/r/c2#0", "not_cross", 7.0, 5.0, False),
    ("A", "A/r/d1#0", "cross_left", 50.0, 7.0, True),  # not a Table I label
    ("B", "B/r/e1#0", "cross_now", 9.0, 9.0, True),
]


def _results() -> pd.DataFrame:
    rows = []
    for intersection, chunk, label, base, other, inside in CASES:
        for method, area, included in (("baseline", base, True), ("m", other, inside)):
            rows.append(
                {
                    "instance_id": chunk,
                    "chunk_id": chunk,
                    "intersection": intersection,
                    "method": method,
                    "label": label,
                    "final_area": area,
                    "included_final": included,
                    "status": "ok" if area != 1500.0 else "fallback_history:no_data",
                }
            )
    return pd.DataFrame(rows)


def test_median_instance_rule_with_ties():
    frame = pd.DataFrame({"chunk_id": ["z", "b", "a", "c"], "final_area": [4.0, 1.0, 3.0, 2.0]})
    assert median_instance(frame)["chunk_id"] == "a"  # median 2.5: c (2) and a (3) tie → "a"
    assert median_instance(frame.iloc[:3])["chunk_id"] == "a"  # odd count: the middle value 3
    frame = pd.DataFrame({"chunk_id": ["c", "a"], "final_area": [2.0, 3.0]})
    assert median_instance(frame)["chunk_id"] == "a"
    with pytest.raises(ValueError, match="no candidates"):
        median_instance(frame.iloc[:0])


def test_pick_instances_per_intersection_and_label():
    picked = pick_instances(_results()).set_index(["intersection", "label"])
    assert picked.loc[("A", "cross_now"), "chunk_id"] == "A/r/a2#0"  # odd count: the middle one
    assert picked.loc[("A", "cross_illegal"), "chunk_id"] == "A/r/b1#0"  # tie → smaller id
    assert picked.loc[("A", "not_cross"), "chunk_id"] == "A/r/c1#0"  # equal areas → smaller id
    assert picked.loc[("A", "cross_illegal"), "label_median"] == 20.0
    assert picked.loc[("B", "cross_now"), "n_label"] == 1
    assert picked.loc[("B", "not_cross"), "n_label"] == 0
    assert pd.isna(picked.loc[("B", "not_cross"), "chunk_id"])
    assert ("A", "cross_left") not in picked.index
    with pytest.raises(ValueError, match="reference method"):
        pick_instances(_results(), reference="labeling")


def test_table_rows_and_averages():
    table = table_i(_results(), ["baseline", "m"])
    rows = table.set_index(["group", "row"])
    scenario = rows.loc[("A", "cross_now")]
    assert scenario["baseline"] == 2.0 and scenario["m"] == 4.0
    assert scenario["m_included"] is False and scenario["m_status"] == "ok"
    mean = rows.loc[("all", "mean (all instances)")]
    assert mean["m"] == pytest.approx(sum(c[4] for c in CASES) / len(CASES))
    assert mean["n"] == len(CASES)
    median = rows.loc[("A", "median (all instances)")]
    assert median["baseline"] == 5.0  # of 1, 2, 3, 30, 10, 5, 5, 7, 50
    conditioned = rows.loc[("all", ROW_CONDITIONED)]
    kept = [c[4] for c in CASES if c[5] and c[4] < 1000]
    assert conditioned["m"] == pytest.approx(sum(kept) / len(kept)) and conditioned["m_n"] == 7
    assert math.isnan(rows.loc[("B", "not_cross")]["m"])
    value, n = conditioned_mean(pd.DataFrame({"final_area": [1.0], "included_final": [False]}))
    assert math.isnan(value) and n == 0


def test_markdown_marks_inclusion_fallbacks_and_the_paper():
    table = table_i(_results(), ["baseline", "m"])
    text = table_i_markdown(table, ["baseline", "m"])
    assert "| A | cross_now | A/r/a2#0 (median of 3) | 2.00 ✓ | 4.00 ✗ |" in text
    assert "| B | not_cross | no instance | – | – |" in text
    assert "(n=7)" in text
    assert "| intersection | row | instance | Baseline | m |" in text  # labels; an unknown id as is
    assert "| cross_illegal | 657.05 |" in text  # the paper's Table I beside
    assert "1500.00 ✓ (fallback_history)" not in text  # a3 is no scenario instance


def test_markdown_leads_with_equal_coverage_and_the_ratio_to_the_box():
    table = table_i(_results(), ["baseline", "m"])
    equal = pd.DataFrame(
        [
            {
                "scope": scope,
                "method": m,
                "level": 0.95,
                "n": 9,
                "coverage": 0.95,
                "mean_area": area,
                "median_area": area,
            }
            for scope in ("all", "A")
            for m, area in (("baseline", 80.0), ("m", 20.0), ("physics", 40.0))
        ]
    )
    text = table_i_markdown(table, ["baseline", "m"], equal)
    assert text.startswith("# Table I at equal coverage (95 %")
    assert text.index("equal coverage") < text.index("uncalibrated")
    lead = text[: text.index("uncalibrated\n")]
    assert "| m | 9 | 95.0 % | 20.00 | 0.50 |" in lead  # smallest first, ÷ the box
    assert "| Physics bound | 9 | 95.0 % | 40.00 | 1.00 |" in lead or "| 40.00 | 1.00 |" in lead
    assert "| Baseline | 9 | 95.0 % | 80.00 | 2.00 |" in lead
    assert table_i_markdown(table, ["baseline", "m"]).startswith("# Table I: final-set area")
