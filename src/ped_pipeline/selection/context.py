"""What a selection method sees: the pedestrian (:class:`InstanceInfo`), the fold
(:class:`FoldContext`), and the method itself (:class:`Method`: ``select`` and an optional
per-fold ``prepare``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from ped_pipeline.reachability import ReachabilityOptions

from .fallback import Selection
from .history import HistoryBank, heading
from .instances import instance_arrays
from .oracle import UNAVAILABLE
from .settings import SelectionSettings


@dataclass(frozen=True)
class InstanceInfo:
    """What a selector may know about the pedestrian: ids, p₀, v₀, its observed chunk (50, 6),
    the oracle label of that chunk and its heading (last 5 rows; NaN if slower than 0.2 m/s).
    ``v0_sets``: the v₀ of the physics bound and of ``input_anchor: pedestrian``
    (``reachability.v0``: measured or causal); None: ``v0``. ``context``: the chunk's context at
    t₀ (the columns of ``chunk_context``, or the predictor's live context), None where unknown."""

    index: int
    instance_id: str
    chunk_id: str
    intersection: str
    track_id: str
    fold: int
    p0: np.ndarray
    v0: np.ndarray
    past: np.ndarray
    label: str
    heading: float
    v0_sets: np.ndarray | None = None
    context: Mapping[str, Any] | None = None


def instance_infos(
    instances: pd.DataFrame,
    chunk_values: Mapping[str, np.ndarray],
    labels: Mapping[str, str],
    v0_sets: np.ndarray,
) -> list[InstanceInfo]:
    """The :class:`InstanceInfo` of every row of an instances table with a ``fold`` column
    (``chunk_values``: chunk_id → observed chunk (50, 6); ``labels``: chunk_id → oracle label)."""
    p0, v0, _ = instance_arrays(instances)
    out = []
    for i, row in enumerate(instances.itertuples(index=False)):
        past = chunk_values[row.chunk_id]
        out.append(
            InstanceInfo(
                index=i,
                instance_id=row.instance_id,
                chunk_id=row.chunk_id,
                intersection=row.intersection,
                track_id=row.track_id,
                fold=int(row.fold),
                p0=p0[i],
                v0=v0[i],
                past=past,
                label=labels.get(row.chunk_id, UNAVAILABLE),
                heading=float(heading(past)),
                v0_sets=v0_sets[i],
            )
        )
    return out


@dataclass
class FoldContext:
    """One fold: its history bank (no test track of the fold), settings, options, fitted state
    (``state[method]``: what the method's ``prepare`` returned for this fold)."""

    fold: int
    bank: HistoryBank
    settings: SelectionSettings
    options: ReachabilityOptions
    state: dict[str, Any] = field(default_factory=dict)


Selector = Callable[[InstanceInfo, FoldContext], Selection]
Preparer = Callable[[FoldContext], Any]


@dataclass(frozen=True)
class Method:
    """A selection method: ``select(info, ctx)`` returns the history positions of one instance
    (or a reason for none); ``prepare(ctx)``, if given, fits its per-fold state once, stored in
    ``ctx.state[name]`` before any ``select`` of that fold. ``select`` runs in worker processes
    (``n_jobs``): it must be a picklable module-level function or ``functools.partial`` of one."""

    select: Selector
    prepare: Preparer | None = None
