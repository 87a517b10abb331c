"""The map over instances: every item's task once, with the shared state, in-process or in a pool."""

from __future__ import annotations

import os

import pytest

from ped_pipeline.parallel import map_instances, worker_count


def _scaled(shared: int, item: int) -> list[tuple[int, int, int]]:
    return [(item, item * shared, os.getpid())]


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_every_item_runs_once_with_the_shared_state(n_jobs):
    done, rows = 0, []
    for count, results in map_instances(_scaled, 3, list(range(20)), n_jobs=n_jobs):
        done += count
        rows += results
    assert done == 20
    assert sorted((item, value) for item, value, _ in rows) == [(i, 3 * i) for i in range(20)]
    pids = {pid for _, _, pid in rows}
    assert (pids == {os.getpid()}) == (n_jobs == 1)  # one job stays in this process


def test_worker_count_follows_joblib():
    assert worker_count(None) == worker_count(0) == 1
    assert worker_count(3) == 3
    assert worker_count(-1) == (os.cpu_count() or 1)
