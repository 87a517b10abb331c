"""The paper's cluster figure: each space reduced to 3 principal components, coloured by cluster.

Figures are built with matplotlib's object API (no pyplot state); Kedro's MatplotlibDataset
saves them.
"""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure
from sklearn.decomposition import PCA

from ped_pipeline.clustering.fit import NOISE

NOISE_COLOUR = (0.6, 0.6, 0.6, 0.25)


def pca_3d(vectors: np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Vectors (N, d) → 3 principal components (N, 3) and their explained variance ratios (3,).

    A space of fewer than 3 dimensions (or points) is padded with zero components.
    """
    vectors = np.asarray(vectors, dtype=np.float64)
    n_components = min(3, vectors.shape[1], len(vectors))
    out = np.zeros((len(vectors), 3))
    ratio = np.zeros(3)
    if n_components:
        pca = PCA(n_components=n_components, random_state=seed)
        out[:, :n_components] = pca.fit_transform(vectors)
        ratio[:n_components] = pca.explained_variance_ratio_
    return out, ratio


def pca_figure(vectors: np.ndarray, labels: np.ndarray, title: str, seed: int = 0) -> Figure:
    """3-D scatter of the first three principal components; clusters in colour, noise grey."""
    points, ratio = pca_3d(vectors, seed)
    labels = np.asarray(labels)
    fig = Figure(figsize=(7, 6), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    noise = labels == NOISE
    ax.scatter(*points[noise].T, s=4, color=NOISE_COLOUR, label=f"noise ({int(noise.sum())})")
    ids = np.unique(labels[~noise])
    palette = colormaps["tab20"].resampled(max(len(ids), 1))
    colours = palette(np.searchsorted(ids, labels[~noise]) % palette.N) if len(ids) else None
    ax.scatter(*points[~noise].T, s=8, c=colours, depthshade=False)
    ax.set_xlabel(f"PC1 ({ratio[0]:.0%})")
    ax.set_ylabel(f"PC2 ({ratio[1]:.0%})")
    ax.set_zlabel(f"PC3 ({ratio[2]:.0%})")
    ax.set_title(
        f"{title}: {len(ids)} clusters, {noise.mean():.0%} noise, {len(labels)} chunks"
        if len(labels)
        else title
    )
    ax.legend(loc="upper left", fontsize="small")
    return fig
