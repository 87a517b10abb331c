"""A map over batches as Ray tasks: the shared state put in the object store once, each task given
its reference (not a pickled copy); an Annoy index travels as the bytes of its file and is loaded
on the worker from a file of its own (an ``AnnoyIndex`` cannot be pickled)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from annoy import AnnoyIndex

from ped_pipeline.clustering import ClusterIndex

from .runtime import require_ray


def _index_state(index: ClusterIndex) -> tuple[bytes, dict[str, Any]]:
    """The Annoy file's bytes and the index's metadata."""
    handle, path = tempfile.mkstemp(suffix=".ann")
    os.close(handle)
    try:
        # Annoy saves only to a file (and then maps that file: it may go once saved).
        if not index.annoy.save(path):
            raise RuntimeError(f"could not write the Annoy index to {path}")
        with open(path, "rb") as file:
            return file.read(), index.metadata()
    finally:
        os.remove(path)


def _index_from_state(state: tuple[bytes, dict[str, Any]]) -> ClusterIndex:
    """The index on this worker: its bytes written to a file of this worker, then loaded."""
    data, metadata = state
    handle, path = tempfile.mkstemp(suffix=".ann")
    with os.fdopen(handle, "wb") as file:
        file.write(data)
    try:
        annoy = AnnoyIndex(int(metadata["dimension"]), metadata["metric"])
        if not annoy.load(path):
            raise RuntimeError(f"could not load the Annoy index from {path}")
    finally:
        os.remove(path)  # the index keeps its memory map
    return ClusterIndex.from_metadata(annoy, metadata)


def ray_map(
    what: str,
    task: Callable[[list, Any], list],
    shared: Any,
    batches: Sequence[Any],
) -> Iterator[tuple[int, list]]:
    """``task([shared_ref], batch)`` for every batch as a Ray task of one CPU (Ray must be
    initialised); yields (batch position, result) as tasks finish. ``shared`` is put once; the
    task receives its reference in a list (so Ray does not fetch it for the task) and fetches it
    itself, once per worker (``ray.get``)."""
    ray = require_ray(what)
    ray.util.register_serializer(
        ClusterIndex, serializer=_index_state, deserializer=_index_from_state
    )
    remote = ray.remote(num_cpus=1)(task)
    reference = ray.put(shared)
    pending = {remote.remote([reference], batch): i for i, batch in enumerate(batches)}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            yield pending.pop(ref), ray.get(ref)
