"""``settle_for_serving``: the heap frozen for the collector, and (glibc) freed memory kept for
the next frame, measured as page faults of a frame-like allocation pattern in fresh processes."""

from __future__ import annotations

import gc
import platform
import subprocess
import sys

import pytest

from ped_pipeline.predict.process import settle_for_serving

# Four 3 MiB arrays alive at once, then freed, 20 times (a frame's activations): the minor page
# faults of the 20, after one warm-up; argv[1] == "settled" settles the process first.
FRAMES = """
import resource, sys
import numpy as np
if sys.argv[1] == "settled":
    from ped_pipeline.predict.process import settle_for_serving
    assert settle_for_serving()["freed_memory_kept"]
def frame():
    live = [np.ones(3 << 17) for _ in range(4)]
    return sum(a[0] for a in live)
frame()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    frame()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def test_the_heap_at_settling_is_frozen() -> None:
    gc.unfreeze()
    try:
        done = settle_for_serving()
        assert done["heap_frozen"]
        assert gc.get_freeze_count() > 1_000  # this test process's modules, pytest's objects …
        assert len(gc.get_objects()) < gc.get_freeze_count()
    finally:
        gc.unfreeze()


@pytest.mark.integration  # two fresh interpreters (~2 s)
@pytest.mark.skipif(
    not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc",
    reason="mallopt is glibc's",
)
def test_a_settled_process_reuses_the_memory_a_frame_freed() -> None:
    def faults(mode: str) -> int:
        run = subprocess.run(
            [sys.executable, "-c", FRAMES, mode], capture_output=True, text=True, check=True
        )
        return int(run.stdout.split()[-1])

    plain, settled = faults("plain"), faults("settled")
    pages = 20 * 4 * (3 << 20) // 4096  # every page of every frame faulted in afresh
    assert plain > pages // 2  # glibc's defaults give the 12 MiB back after each frame
    assert settled < pages // 100
