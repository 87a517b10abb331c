"""Nearest-cluster index: Annoy over the non-noise history chunks of one space (docs/method.md §3).

The paper's rule: a query gets the cluster of its single nearest indexed chunk, and is rejected
when that distance exceeds a threshold ("cluster distance filter"). Here the threshold is set per
space by a rule (``threshold_from_rule``): by default the 99th percentile of the leave-one-out
nearest-neighbour distance of the history chunks to the index, because one fixed value (the
paper's 3) cannot fit two spaces of different scale (docs/method.md §7.4). ``k_nearest`` > 1 gives a
majority vote of the k nearest chunks instead (ties: the cluster with the nearest member).

On disk an index is two files (:func:`write_index`, :func:`read_index`): Annoy's ``.ann`` and a JSON
sidecar of the same name with what a query needs (dimension, metric, item → chunk_id and cluster,
threshold); the Kedro dataset :class:`~ped_pipeline.datasets.annoy_index.AnnoyIndexDataset` and the
predictor folder (:mod:`ped_pipeline.predict.bundle`) both store it so.

``exact_neighbours`` is the brute-force numpy reference, computed in blocks of bounded size so that
no N×N matrix is ever held; ``compare_with_exact`` measures how often Annoy's label agrees with it.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from annoy import AnnoyIndex

METRICS = ("euclidean", "angular", "manhattan")
THRESHOLD_RULES = ("loo_percentile", "fixed", "none")
REJECTED = -1  # the cluster of a query beyond the distance threshold (or of an empty index)
BLOCK_ELEMENTS = 1 << 22  # at most this many query × item distances in memory at once (32 MiB)
FORMAT_VERSION = 1  # of the sidecar


class IndexFileError(ValueError):
    """An index's files that this code cannot read: another format, or trees and sidecar apart."""


@dataclass(frozen=True)
class Assignment:
    """Per query: the vote before the threshold, its distance, and the accepted cluster."""

    nearest_cluster: np.ndarray  # (M,) int: cluster chosen by the k-nearest rule
    distance: np.ndarray  # (M,) float: distance to the nearest member of that cluster
    chunk_id: np.ndarray  # (M,) str: that member
    accepted: np.ndarray  # (M,) bool: distance <= threshold (all True without a threshold)
    cluster: np.ndarray  # (M,) int: nearest_cluster where accepted, else REJECTED


@dataclass
class ClusterIndex:
    """An Annoy index of one space with what a query needs: item → chunk_id and cluster, threshold.

    An ``AnnoyIndex`` can be neither pickled nor copied: pass it between Kedro nodes through
    ``ped_pipeline.datasets.annoy_index.AnnoyIndexDataset`` (or ``MemoryDataset(copy_mode="assign")``).
    """

    annoy: AnnoyIndex
    chunk_ids: np.ndarray
    clusters: np.ndarray
    metric: str
    n_trees: int
    search_k: int
    seed: int
    k_nearest: int = 1
    threshold: float | None = None
    threshold_info: dict[str, Any] = field(default_factory=dict)

    @property
    def dimension(self) -> int:
        return int(self.annoy.f)

    def __len__(self) -> int:
        return len(self.chunk_ids)

    def query(self, vectors: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The k nearest items (M, k) and distances (M, k), nearest first; −1 / inf past the end.

        Annoy answers one vector per call; this loop over queries is the library's own API.
        """
        vectors = _as_queries(vectors, self.dimension)
        items = np.full((len(vectors), k), -1, dtype=np.int64)
        distances = np.full((len(vectors), k), np.inf)
        for row, vector in enumerate(vectors):
            found, dist = self.annoy.get_nns_by_vector(
                vector.tolist(), k, search_k=self.search_k, include_distances=True
            )
            items[row, : len(found)] = found
            distances[row, : len(dist)] = dist
        return items, distances

    def assign(self, vectors: np.ndarray, k: int | None = None) -> Assignment:
        """Cluster and distance of each query vector (M, d) by the index's rule and threshold."""
        k = self.k_nearest if k is None else k
        items, distances = self.query(vectors, k)
        return _assignment(items, distances, self.clusters, self.chunk_ids, self.threshold)

    def item_vectors(self) -> np.ndarray:
        """The indexed vectors as Annoy stores them (float32 precision), (n, d)."""
        return np.array(
            [self.annoy.get_item_vector(i) for i in range(len(self))], dtype=np.float64
        ).reshape(len(self), self.dimension)

    def metadata(self) -> dict[str, Any]:
        """Everything but the Annoy trees, JSON-ready (``AnnoyIndexDataset`` stores it beside them)."""
        return {
            "dimension": self.dimension,
            "metric": self.metric,
            "n_trees": self.n_trees,
            "search_k": self.search_k,
            "seed": self.seed,
            "k_nearest": self.k_nearest,
            "threshold": self.threshold,
            "threshold_info": self.threshold_info,
            "n_items": len(self),
            "chunk_ids": [str(c) for c in self.chunk_ids],
            "clusters": [int(c) for c in self.clusters],
        }

    @classmethod
    def from_metadata(cls, annoy: AnnoyIndex, metadata: dict[str, Any]) -> ClusterIndex:
        if annoy.get_n_items() != metadata["n_items"]:
            raise ValueError(
                f"the Annoy file holds {annoy.get_n_items()} items, its metadata "
                f"{metadata['n_items']}"
            )
        return cls(
            annoy=annoy,
            chunk_ids=np.asarray(metadata["chunk_ids"], dtype=object),
            clusters=np.asarray(metadata["clusters"], dtype=np.int64),
            metric=metadata["metric"],
            n_trees=int(metadata["n_trees"]),
            search_k=int(metadata["search_k"]),
            seed=int(metadata["seed"]),
            k_nearest=int(metadata["k_nearest"]),
            threshold=metadata["threshold"],
            threshold_info=dict(metadata.get("threshold_info", {})),
        )


def index_sidecar(path: str | Path) -> Path:
    """The JSON sidecar of the index whose Annoy file is ``path``."""
    return Path(path).with_suffix(".json")


def write_index(
    index: ClusterIndex, path: str | Path, sidecar: str | Path, prefault: bool = False
) -> None:
    """The Annoy trees to ``path`` and the metadata to ``sidecar`` (given apart, so that a caller
    can write both to temporary files)."""
    if not index.annoy.save(str(path), prefault=prefault):
        raise OSError(f"Annoy could not write {path}")
    meta = {"format_version": FORMAT_VERSION, **index.metadata()}
    Path(sidecar).write_text(json.dumps(meta, indent=1))


def read_index(path: str | Path, prefault: bool = False) -> ClusterIndex:
    """The index written by :func:`write_index` to ``path`` and its sidecar (Annoy maps the file:
    keep it while the index is used)."""
    sidecar = index_sidecar(path)
    meta = json.loads(sidecar.read_text())
    if meta.get("format_version") != FORMAT_VERSION:
        raise IndexFileError(
            f"{sidecar}: format_version {meta.get('format_version')!r}, "
            f"this code reads {FORMAT_VERSION}"
        )
    annoy = AnnoyIndex(int(meta["dimension"]), meta["metric"])
    annoy.load(str(path), prefault=prefault)
    try:
        return ClusterIndex.from_metadata(annoy, meta)
    except ValueError as error:
        raise IndexFileError(f"{path}: {error}") from error


def build_index(
    chunk_ids: Sequence[str],
    vectors: np.ndarray,
    labels: np.ndarray,
    *,
    n_trees: int = 10,
    search_k: int = 1000,
    metric: str = "euclidean",
    seed: int = 0,
    n_jobs: int = 1,
    k_nearest: int = 1,
) -> ClusterIndex:
    """An Annoy index over the non-noise rows (label ≥ 0) of ``vectors`` (N, d).

    ``n_jobs`` 1 (one build thread) keeps the trees identical from run to run for a given seed.
    """
    if metric not in METRICS:
        raise ValueError(f"annoy metric {metric!r}: expected one of {METRICS}")
    if k_nearest < 1:
        raise ValueError(f"k_nearest must be ≥ 1, got {k_nearest}")
    vectors = np.asarray(vectors, dtype=np.float64)
    labels = np.asarray(labels, dtype=np.int64)
    keep = labels >= 0
    annoy = AnnoyIndex(vectors.shape[1], metric)
    annoy.set_seed(int(seed))
    for item, vector in enumerate(vectors[keep]):
        annoy.add_item(item, vector.tolist())
    annoy.build(int(n_trees), n_jobs=int(n_jobs))
    return ClusterIndex(
        annoy=annoy,
        chunk_ids=np.asarray(chunk_ids, dtype=object)[keep],
        clusters=labels[keep],
        metric=metric,
        n_trees=int(n_trees),
        search_k=int(search_k),
        seed=int(seed),
        k_nearest=int(k_nearest),
    )


def exact_neighbours(
    queries: np.ndarray,
    items: np.ndarray,
    k: int = 1,
    metric: str = "euclidean",
    *,
    exclude: np.ndarray | None = None,
    block_elements: int = BLOCK_ELEMENTS,
) -> tuple[np.ndarray, np.ndarray]:
    """Brute-force k nearest items (M, k) and distances (M, k), nearest first, in Annoy's metrics.

    ``exclude[i]`` ≥ 0 removes that item from query i's candidates (leave-one-out). Queries are
    processed in blocks of at most ``block_elements`` distances; −1 / inf pad rows past the end.
    """
    if metric not in METRICS:
        raise ValueError(f"metric {metric!r}: expected one of {METRICS}")
    queries = np.atleast_2d(np.asarray(queries, dtype=np.float64))
    items = np.asarray(items, dtype=np.float64).reshape(-1, queries.shape[1])
    if metric == "angular":
        queries, items = _unit(queries), _unit(items)
    n_items = len(items)
    out_items = np.full((len(queries), k), -1, dtype=np.int64)
    out_dist = np.full((len(queries), k), np.inf)
    kk = min(k, n_items)
    if kk == 0 or len(queries) == 0:
        return out_items, out_dist
    per_item = n_items * (queries.shape[1] if metric == "manhattan" else 1)
    rows = max(1, block_elements // max(per_item, 1))
    squared = (items**2).sum(axis=1)
    for start in range(0, len(queries), rows):
        block = queries[start : start + rows]
        dist = _distances(block, items, squared, metric)
        if exclude is not None:
            own = np.asarray(exclude[start : start + rows])
            hit = np.flatnonzero(own >= 0)
            dist[hit, own[hit]] = np.inf
        part = (
            np.argpartition(dist, kk - 1, axis=1)[:, :kk]
            if kk < n_items
            else np.broadcast_to(np.arange(n_items), (len(block), n_items)).copy()
        )
        part_dist = np.take_along_axis(dist, part, axis=1)
        order = np.argsort(part_dist, axis=1, kind="stable")
        out_items[start : start + len(block), :kk] = np.take_along_axis(part, order, axis=1)
        out_dist[start : start + len(block), :kk] = np.take_along_axis(part_dist, order, axis=1)
    out_items[~np.isfinite(out_dist)] = -1
    return out_items, out_dist


def _distances(
    queries: np.ndarray, items: np.ndarray, squared: np.ndarray, metric: str
) -> np.ndarray:
    """(M, N) distances of queries to items (angular: both already unit vectors; ``squared``:
    the items' squared norms)."""
    if metric == "manhattan":
        return np.abs(queries[:, None, :] - items[None, :, :]).sum(axis=2)
    dist = (queries**2).sum(axis=1)[:, None] + squared[None, :] - 2.0 * queries @ items.T
    return np.sqrt(np.maximum(dist, 0.0, out=dist), out=dist)


@dataclass(frozen=True)
class ClusterMembers:
    """Indexed vectors grouped by cluster, for each cluster's distance to a query (that of its
    nearest member, as :func:`exact_neighbours` measures it). The items' squared norms and their
    grouping by cluster do not depend on the query: made once (:meth:`of`), not per query."""

    items: np.ndarray  # (N, d) float64; angular: unit vectors
    squared: np.ndarray  # (N,) the items' squared norms
    by_cluster: np.ndarray  # (N,) item positions sorted by cluster (stable)
    starts: np.ndarray  # where each cluster's items begin in ``by_cluster``
    ids: np.ndarray  # the clusters, ascending
    metric: str

    @classmethod
    def of(
        cls, items: np.ndarray, clusters: np.ndarray, metric: str = "euclidean"
    ) -> ClusterMembers:
        """``items`` (N, d) labelled ``clusters`` (N,)."""
        if metric not in METRICS:
            raise ValueError(f"metric {metric!r}: expected one of {METRICS}")
        items = np.asarray(items, dtype=np.float64)
        items = items.reshape(len(items), -1) if items.size else np.zeros((0, 0))
        if metric == "angular" and len(items):
            items = _unit(items)
        labels = np.asarray(clusters, dtype=np.int64)
        by_cluster = np.argsort(labels, kind="stable")
        ordered = labels[by_cluster]
        starts = np.flatnonzero(np.r_[True, ordered[1:] != ordered[:-1]]) if len(labels) else []
        return cls(
            items,
            (items**2).sum(axis=1),
            by_cluster,
            np.asarray(starts, dtype=np.int64),
            ordered[starts],
            metric,
        )

    def nearest(self, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The clusters (with a finite distance) and their distances to ``query`` (d,), nearest
        first (ties: the lower cluster id first)."""
        if len(self.items) == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        q = np.asarray(query, dtype=np.float64).reshape(1, -1)
        if q.shape[1] != self.items.shape[1]:
            raise ValueError(f"query has {q.shape[1]} values, the items {self.items.shape[1]}")
        if self.metric == "angular":
            q = _unit(q)
        dist = _distances(q, self.items, self.squared, self.metric)[0]
        best = np.minimum.reduceat(dist[self.by_cluster], self.starts)
        finite = np.isfinite(best)
        order = np.argsort(best[finite], kind="stable")
        return self.ids[finite][order], best[finite][order]


def nearest_member_distances(
    query: np.ndarray, items: np.ndarray, clusters: np.ndarray, metric: str = "euclidean"
) -> tuple[np.ndarray, np.ndarray]:
    """Each cluster's distance to a query (d,): that of its nearest member among ``items`` (N, d)
    labelled ``clusters`` (N,) (:class:`ClusterMembers`, made for this one query). The clusters
    (with a finite distance) and their distances, nearest first (ties: the lower cluster id
    first)."""
    return ClusterMembers.of(items, clusters, metric).nearest(query)


def leave_one_out_distances(
    vectors: np.ndarray,
    indexed: np.ndarray,
    metric: str = "euclidean",
    block_elements: int = BLOCK_ELEMENTS,
) -> np.ndarray:
    """For each history vector (N, d): distance to the nearest *other* indexed vector, (N,).

    ``indexed`` (N,) marks the rows that are in the index (non-noise); a noise row's nearest indexed
    vector is never itself, an indexed row's own entry is left out. This is the distance a query
    drawn like the history would see, so its percentiles calibrate the rejection threshold.
    """
    indexed = np.asarray(indexed, dtype=bool)
    position = np.where(indexed, np.cumsum(indexed) - 1, -1)
    _, dist = exact_neighbours(
        vectors,
        np.asarray(vectors)[indexed],
        1,
        metric,
        exclude=position,
        block_elements=block_elements,
    )
    return dist[:, 0]


def threshold_from_rule(
    rule: str, loo_distances: np.ndarray, percentile: float = 99.0, fixed_value: float = 3.0
) -> tuple[float | None, dict[str, Any]]:
    """The rejection threshold of one space and a record of how it was set.

    ``loo_percentile``: that percentile of the finite leave-one-out distances (the default, 99);
    ``fixed``: ``fixed_value`` (the paper: 3 for both spaces); ``none``: no rejection.
    """
    if rule not in THRESHOLD_RULES:
        raise ValueError(f"threshold rule {rule!r}: expected one of {THRESHOLD_RULES}")
    finite = np.asarray(loo_distances, dtype=np.float64)
    finite = finite[np.isfinite(finite)]
    info: dict[str, Any] = {"rule": rule, "loo_distance_n": int(len(finite))}
    if len(finite):
        q = np.percentile(finite, [50, 90, 99, 100])
        info["loo_distance_quantiles"] = {
            "p50": float(q[0]),
            "p90": float(q[1]),
            "p99": float(q[2]),
            "max": float(q[3]),
        }
    if rule == "fixed":
        value: float | None = float(fixed_value)
        info["fixed_value"] = value
    elif rule == "loo_percentile":
        info["percentile"] = float(percentile)
        value = float(np.percentile(finite, percentile)) if len(finite) else None
        if value is None:
            info["note"] = "empty index: no distance to calibrate on, every query is rejected"
    else:
        value = None
    if value is not None and len(finite):
        info["history_share_beyond"] = float((finite > value).mean())
    info["value"] = value
    return value, info


def assign_exact(
    queries: np.ndarray,
    items: np.ndarray,
    clusters: np.ndarray,
    chunk_ids: np.ndarray,
    *,
    k: int = 1,
    metric: str = "euclidean",
    threshold: float | None = None,
    block_elements: int = BLOCK_ELEMENTS,
) -> Assignment:
    """``ClusterIndex.assign`` with exact numpy neighbours instead of Annoy's (the reference)."""
    found, dist = exact_neighbours(queries, items, k, metric, block_elements=block_elements)
    return _assignment(
        found, dist, np.asarray(clusters), np.asarray(chunk_ids, dtype=object), threshold
    )


def compare_with_exact(
    index: ClusterIndex,
    queries: np.ndarray,
    items: np.ndarray | None = None,
    block_elements: int = BLOCK_ELEMENTS,
) -> tuple[Assignment, dict[str, Any]]:
    """Annoy's assignment of ``queries`` and how well it matches the exact one.

    ``items`` are the indexed vectors in item order (default: as Annoy stores them). Returns the
    Annoy assignment and: n_queries, agreement (same cluster before the threshold), same_item,
    share beyond the threshold (Annoy and exact), mean distance (Annoy and exact).
    """
    queries = np.asarray(queries, dtype=np.float64).reshape(-1, index.dimension)
    annoy = index.assign(queries)
    summary: dict[str, Any] = {
        "n_queries": int(len(queries)),
        "k_nearest": index.k_nearest,
        "search_k": index.search_k,
        "n_trees": index.n_trees,
        "threshold": index.threshold,
    }
    if len(queries) == 0:
        summary["note"] = "no queries (no test chunks)"
        return annoy, summary
    if len(index) == 0:
        summary["note"] = "empty index (no non-noise history chunk): every query is rejected"
        summary["share_beyond_threshold"] = 1.0
        return annoy, summary
    items = index.item_vectors() if items is None else items
    exact = assign_exact(
        queries,
        items,
        index.clusters,
        index.chunk_ids,
        k=index.k_nearest,
        metric=index.metric,
        threshold=index.threshold,
        block_elements=block_elements,
    )
    summary.update(
        {
            "agreement": float((annoy.nearest_cluster == exact.nearest_cluster).mean()),
            "same_item": float((annoy.chunk_id == exact.chunk_id).mean()),
            "share_beyond_threshold": float((~annoy.accepted).mean()),
            "share_beyond_threshold_exact": float((~exact.accepted).mean()),
            "mean_distance": float(annoy.distance.mean()),
            "mean_distance_exact": float(exact.distance.mean()),
        }
    )
    return annoy, summary


def _assignment(
    items: np.ndarray,
    distances: np.ndarray,
    clusters: np.ndarray,
    chunk_ids: np.ndarray,
    threshold: float | None,
) -> Assignment:
    """The k-nearest majority vote (k = 1: the nearest item's cluster) and the threshold."""
    valid = items >= 0
    labels = np.where(valid, clusters[np.where(valid, items, 0)] if len(clusters) else -1, REJECTED)
    # votes[i, j]: how many of query i's neighbours share neighbour j's cluster. The first column
    # with the most votes is the nearest member of a winning cluster, so ties go to the cluster
    # whose member is nearest.
    votes = ((labels[:, :, None] == labels[:, None, :]) & valid[:, None, :]).sum(axis=2)
    votes[~valid] = -1
    winner = np.argmax(votes, axis=1)[:, None]
    found = np.take_along_axis(valid, winner, axis=1)[:, 0]
    nearest_cluster = np.where(found, np.take_along_axis(labels, winner, axis=1)[:, 0], REJECTED)
    distance = np.where(found, np.take_along_axis(distances, winner, axis=1)[:, 0], np.inf)
    item = np.take_along_axis(items, winner, axis=1)[:, 0]
    chunk_id = np.where(
        found,
        np.asarray(chunk_ids, dtype=object)[np.where(found, item, 0)] if len(chunk_ids) else None,
        None,
    )
    accepted = found & (distance <= threshold if threshold is not None else True)
    return Assignment(
        nearest_cluster=nearest_cluster.astype(np.int64),
        distance=distance,
        chunk_id=chunk_id,
        accepted=accepted,
        cluster=np.where(accepted, nearest_cluster, REJECTED).astype(np.int64),
    )


def _as_queries(vectors: np.ndarray, dimension: int) -> np.ndarray:
    vectors = np.asarray(vectors, dtype=np.float64)
    vectors = vectors.reshape(0, dimension) if vectors.size == 0 else np.atleast_2d(vectors)
    if vectors.shape[1] != dimension:
        raise ValueError(f"query vectors have {vectors.shape[1]} dimensions, the index {dimension}")
    if not np.isfinite(vectors).all():
        raise ValueError("query vectors hold NaN or inf")
    return vectors


def _unit(vectors: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(vectors, axis=1, keepdims=True)
    return vectors / np.where(norm > 0, norm, 1.0)
