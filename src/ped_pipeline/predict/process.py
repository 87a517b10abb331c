"""A process that loads one predictor and answers many frames with it (the served model, the
replay, the frame benchmark): its heap frozen for the garbage collector and its freed memory kept
for the next frame (docs/predict.md, "Serving"). The library itself leaves a caller's process as
it is; these entry points call :func:`settle_for_serving` after the load."""

from __future__ import annotations

import ctypes
import gc
import logging
import sys

from ped_pipeline.reachability import load_compiled
from ped_pipeline.selection import history

logger = logging.getLogger(__name__)

# glibc's mallopt parameters (malloc.h) and the values set: blocks up to 32 MiB (glibc's largest
# threshold) come from the heap, and up to 256 MiB of freed heap stay in the process.
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 32 << 20
TRIM_THRESHOLD = 256 << 20


def settle_for_serving() -> dict[str, bool]:
    """Tune this process for many frames after the predictor's load; returns what was done.

    * ``compiled_loaded``: the compiled code of the reachability recursion and of the chunks'
      rotation and anchoring is loaded (or compiled) now, not by the first frame
      (:func:`~ped_pipeline.reachability.load_compiled`,
      :func:`~ped_pipeline.selection.history.load_compiled`).
    * ``heap_frozen``: ``gc.collect()`` then ``gc.freeze()``. The loaded process holds ~600,000
      objects (the predictor, torch, pandas, MLflow); a frame's answers promote enough objects
      to set off a full collection every ~30 frames, which walked all of them (~0.5 s). Frozen,
      it walks only what came after the load (~2 ms).
    * ``freed_memory_kept`` (glibc only): ``mallopt`` so that the encoder's activations and the
      reachability arrays of one frame (a few MiB each) are reused by the next instead of being
      returned to the system and faulted in again (~2,000 page faults a frame of 32 before; the
      encoder's forward ~15 % faster).
    """
    load_compiled()  # before the freeze: what they load is frozen too
    history.load_compiled()
    gc.collect()  # the load's garbage is freed, not frozen
    gc.freeze()
    return {
        "compiled_loaded": True,
        "heap_frozen": True,
        "freed_memory_kept": _keep_freed_memory(),
    }


def _keep_freed_memory() -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:  # not glibc (musl, …): its allocator keeps its own policy
        logger.debug("no libc.so.6: the allocator's thresholds are left as they are")
        return False
    mallopt = getattr(libc, "mallopt", None)
    if mallopt is None:
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    )
