"""Starting or joining Ray: a local instance with ``num_cpus`` cores, or an existing cluster at an
address (``RAY_ADDRESS`` when none is given)."""

from __future__ import annotations

import importlib
import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

from ped_pipeline.errors import UserError

EXTRA = 'pip install -e ".[ray]"'


def require_ray(what: str, module: str = "ray") -> ModuleType:
    """``module`` imported, or a one-line :class:`UserError` naming ``what`` needs it and the extra."""
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise UserError(
            f"{what} needs Ray ({error.name} is not installed): install the ray extra, {EXTRA}"
        ) from None


def ensure_ray(what: str, address: str | None = None, num_cpus: int | None = None) -> bool:
    """Ray initialised in this process; True when this call started it.

    A Ray already initialised is used as it is. Otherwise ``address`` (or ``RAY_ADDRESS``) joins
    that cluster; without either a local Ray starts with ``num_cpus`` cores (None: the
    machine's), no dashboard and only warnings in the console. Ray shuts down with the process
    (or with :func:`ray_session`).
    """
    ray = require_ray(what)
    if ray.is_initialized():
        return False
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no prompt, no phoning home
    address = address or os.environ.get("RAY_ADDRESS") or None
    ray.init(
        address=address,
        num_cpus=None if address else num_cpus,
        include_dashboard=False,
        logging_level=logging.WARNING,
        log_to_driver=False,
    )
    return True


@contextmanager
def ray_session(
    what: str, address: str | None = None, num_cpus: int | None = None
) -> Iterator[ModuleType]:
    """Ray for the duration of the block (:func:`ensure_ray`); shut down at its end if the block
    started it."""
    started = ensure_ray(what, address, num_cpus)
    ray = require_ray(what)
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()
