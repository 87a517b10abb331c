"""PCA figures: 3 components, clusters coloured, noise grey, written as PNG."""

import numpy as np
from kedro_datasets.matplotlib import MatplotlibDataset

from ped_pipeline.clustering import pca_3d, pca_figure


def test_pca_reduces_to_three_components_and_pads_small_spaces():
    rng = np.random.default_rng(0)
    points, ratio = pca_3d(rng.normal(size=(50, 8)))
    assert points.shape == (50, 3) and 0 < ratio.sum() <= 1
    points, ratio = pca_3d(rng.normal(size=(10, 2)))
    assert (points[:, 2] == 0).all() and ratio[2] == 0


def test_figure_is_written_as_png(tmp_path):
    rng = np.random.default_rng(0)
    vectors = rng.normal(size=(60, 6))
    labels = np.r_[np.full(20, -1), np.zeros(20), np.ones(20)].astype(int)
    fig = pca_figure(vectors, labels, "Raw features")
    assert fig.axes[0].name == "3d"
    assert "2 clusters" in fig.axes[0].get_title() and "33% noise" in fig.axes[0].get_title()
    path = tmp_path / "raw_pca.png"
    MatplotlibDataset(filepath=str(path)).save(fig)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    MatplotlibDataset(filepath=str(tmp_path / "noise.png")).save(
        pca_figure(vectors, np.full(60, -1), "all noise")
    )
    assert (tmp_path / "noise.png").stat().st_size > 0
