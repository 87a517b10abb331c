"""Every method's set-centre ADE / FDE beside constant velocity (evaluation.centre_errors)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ped_pipeline.evaluation.centre_errors import centre_errors, centre_errors_markdown


def test_ade_fde_and_their_ratios_to_the_box():
    rows = pd.DataFrame(
        {
            "instance_id": ["a", "a", "b", "b"],
            "method": ["learned_centre", "physics"] * 2,
            "centre_error_per_step": [[0.0, 1.0], [1.0, 4.0], [2.0, 3.0], [1.0, 2.0]],
        }
    )
    table = centre_errors(rows).set_index("method")
    # learned: mean of 0, 1, 2, 3 = 1.5, last steps 1 and 3 → 2; physics: 2.0 and 3.0
    assert table.loc["learned_centre", ["ade", "fde"]].tolist() == [1.5, 2.0]
    assert table.loc["physics", ["ade", "fde"]].tolist() == [2.0, 3.0]
    assert table.loc["learned_centre", "ade_ratio"] == pytest.approx(0.75)
    assert table.loc["learned_centre", "fde_ratio"] == pytest.approx(2 / 3)
    assert list(table.index) == ["learned_centre", "physics"]  # the rows' order
    markdown = centre_errors_markdown(table.reset_index(), 2, 0.1, "Test rows")
    assert "| Learned centre | 2 | 1.500 | 2.000 | 0.750 | 0.667 |" in markdown
    no_box = centre_errors(rows[rows["method"] != "physics"])
    assert np.isnan(no_box["ade_ratio"]).all()
    with pytest.raises(ValueError, match="centre_error_per_step"):
        centre_errors(rows.drop(columns="centre_error_per_step"))
