"""The repository stands alone: no tracked file points at a folder outside it."""

from __future__ import annotations

import subprocess

import pytest
from conftest import PROJECT_ROOT, SIND

pytestmark = pytest.mark.integration  # git in a subprocess

OUTSIDE = "\\.\\./" + "shared"  # written in two parts so that this file does not match itself


def test_no_tracked_file_refers_to_a_folder_beside_the_repository():
    found = subprocess.run(
        ["git", "grep", "-n", "-e", OUTSIDE, "--", "."],
        cwd=PROJECT_ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    assert found.returncode == 1, f"tracked files refer outside the repository:\n{found.stdout}"


def test_the_sind_sample_and_its_licence_ship_with_the_repository():
    tracked = subprocess.run(
        ["git", "ls-files", "--", str(SIND.relative_to(PROJECT_ROOT))],
        cwd=PROJECT_ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    tracks = [p for p in tracked if p.endswith("Ped_smoothed_tracks.csv")]
    assert len(tracks) == 5  # Changchun, Chongqing and the three Tianjin scenario tracks
    licence = (SIND / "README.md").read_text()
    assert "CC0" in licence and "commercial" in licence and "Xu" in licence
