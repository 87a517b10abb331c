"""The map over instances: ``task(shared, item)`` for every item, in this process, in a process
pool, or as Ray tasks (``reachability.backend``, docs/scale.md), yielding each batch's results as
it finishes (in no set order: the caller orders them).

``shared`` (e.g. a fold's context and selectors) reaches each worker once, through the pool's
initializer or the Ray object store, not once per item.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

Task = Callable[[Any, Any], list]

# The one module-level state of the map: what a worker's initializer receives (the task and the
# shared state), set once per worker process (and in-process for one job) and read by every batch
# that worker runs.
_WORKER: dict[str, Any] = {}


def worker_count(n_jobs: int | None) -> int:
    """Processes for ``n_jobs`` (joblib's convention): None or 0 is 1, −1 every core, −2 all but
    one."""
    if n_jobs is None or n_jobs == 0:
        return 1
    return max(1, (os.cpu_count() or 1) + 1 + n_jobs) if n_jobs < 0 else int(n_jobs)


def _init_worker(task: Task, shared: Any) -> None:
    _WORKER["task"], _WORKER["shared"] = task, shared


def _run_batch(batch: Sequence[Any]) -> list:
    task, shared = _WORKER["task"], _WORKER["shared"]
    return [result for item in batch for result in task(shared, item)]


def _ray_batch(shared: list, batch: Sequence[Any]) -> list:
    """A Ray task's batch: the task and shared state come from the object store, fetched once per
    worker and reference (``ray_map``)."""
    import ray

    (reference,) = shared
    if _WORKER.get("reference") != reference.hex():
        _init_worker(*ray.get(reference))
        _WORKER["reference"] = reference.hex()
    return _run_batch(batch)


def _batches(items: Sequence[Any], size: int) -> list[Sequence[Any]]:
    return [items[i : i + size] for i in range(0, len(items), size)]


def map_instances(
    task: Task,
    shared: Any,
    items: Sequence[Any],
    *,
    n_jobs: int = 1,
    backend: str = "process",
) -> Iterator[tuple[int, list]]:
    """Yield (items done, their results concatenated) until every item's ``task(shared, item)``
    (a list) has run. ``task`` must be a picklable module-level function.

    ``backend`` (``selection.settings.BACKENDS``): ``ray`` runs batches of about a quarter of ``items`` per job as Ray tasks (a running
    Ray, ``RAY_ADDRESS``'s, or a local one of ``n_jobs`` cores); ``process`` runs them in a pool
    of ``n_jobs`` processes, or one item at a time in this process for one job or one item.
    """
    batches = _batches(items, max(1, len(items) // (4 * n_jobs)))
    if backend == "ray":
        from ped_pipeline.parallel.ray_map import ray_map
        from ped_pipeline.parallel.runtime import ensure_ray

        what = "reachability.backend: ray"
        ensure_ray(what, num_cpus=n_jobs)
        for i, results in ray_map(what, _ray_batch, (task, shared), batches):
            yield len(batches[i]), results
    elif n_jobs <= 1 or len(items) < 2:
        _init_worker(task, shared)
        for item in items:
            yield 1, _run_batch([item])
    else:
        with ProcessPoolExecutor(n_jobs, initializer=_init_worker, initargs=(task, shared)) as pool:
            futures = {pool.submit(_run_batch, batch): len(batch) for batch in batches}
            for future in as_completed(futures):
                yield futures[future], future.result()
