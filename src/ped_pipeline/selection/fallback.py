"""The fallback chain: never a dropped pedestrian (docs/method.md §5).

A method's selection either names history chunks or says why it has none (a *reason*:
``no_data``, ``unavailable``, ``no_continuation`` …). The chain, first step that yields sets:

1. the method's own chunks → status ``ok`` (``fallback_coarser:<step>`` where the method served
   them from a coarser step of its own chain, e.g. ``context_clusters``' keys);
2. all history chunks of the pedestrian's own intersection → ``fallback_history:<reason>``;
3. the physics bound → ``fallback_physics:<reason>``.

A method that selects only own-intersection chunks (``baseline``, ``labeling``, ``all_history``;
any method with ``own_intersection_only``) in a bank without any chunk of the pedestrian's
intersection (``reachability.cv_by: intersection``) has the reason ``no_own_intersection_history``.

A reachability failure (an exception of the core, or non-finite sets) is a reason too
(``reach_error``). No size cap: a huge set is reported, not dropped.

A selection of several *parts* (a union method: each part its own history, docs/selection.md,
"Unions") runs step 1 on every part: the parts that yield sets form a
:class:`~.unions.UnionResult` (one part left: that part's sets); only when none does, the chain
falls back (with the first part's reason), to one set as for any method.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ped_pipeline.reachability import ReachabilityResult

from .history import HistoryBank
from .unions import UnionResult

OK = "ok"
FALLBACK_HISTORY = "fallback_history"
FALLBACK_PHYSICS = "fallback_physics"
# The method's own chunks, from a coarser step of its own chain (``Selection.coarser``).
FALLBACK_COARSER = "fallback_coarser"
# The bank holds no chunk of the pedestrian's intersection (e.g. ``cv_by: intersection``), so a
# method that selects only own-intersection chunks cannot serve (the methods and ``frame:
# absolute`` report it).
NO_OWN_HISTORY = "no_own_intersection_history"


@dataclass(frozen=True)
class Selection:
    """What a method chose: positions in the fold's history bank, or the reason it chose none.

    ``rotation``: optional angle per selected chunk (rad), applied about the chunk's row 0.
    ``coarser``: (step, reason) where the chunks come from a coarser step of the method's own
    chain (status ``fallback_coarser:<step>``, the reason its first step did not serve).
    ``parts``: a union method's selections, one per part (each with its own index and
    rotation); the sets are then the union of the parts' sets.
    """

    index: np.ndarray | None = None
    reason: str | None = None
    rotation: np.ndarray | None = None
    coarser: tuple[str, str] | None = None
    parts: tuple[Selection, ...] | None = None

    @classmethod
    def none(cls, reason: str) -> Selection:
        return cls(index=None, reason=reason)


@dataclass(frozen=True)
class Outcome:
    """Result of the chain: status, the reason if it fell back, the sets (None = physics bound),
    chunks selected (before the continuation filter) and used, and chunks dropped for lack of
    continuation rows."""

    status: str
    reason: str | None
    result: ReachabilityResult | UnionResult | None
    k_selected: int
    k_used: int
    dropped: int


def _try(
    reach: Callable[[np.ndarray], ReachabilityResult], history: np.ndarray
) -> tuple[ReachabilityResult | None, str | None]:
    try:
        result = reach(history)
    except (ValueError, np.linalg.LinAlgError, FloatingPointError, OverflowError):
        return None, "reach_error"
    return (result, None) if result.finite else (None, "reach_error")


def run_chain(
    selection: Selection,
    bank: HistoryBank,
    intersection: str,
    mode: str,
    reach: Callable[[np.ndarray], ReachabilityResult],
    *,
    own_intersection_only: bool = False,
) -> Outcome:
    """Apply the chain to one method's selection for one pedestrian.

    Args:
        selection: the method's :class:`Selection`.
        bank: the fold's history (never holds a test track of the fold).
        intersection: the pedestrian's intersection.
        mode: ``matched`` or ``continuation``.
        reach: history (K, L, 4) → reachable sets (the core with the run's options and p₀).
        own_intersection_only: drop selected chunks of other intersections (``frame: absolute``).
    """
    reason = selection.reason
    k_selected = dropped = 0
    if reason is None:
        own = [
            _own_sets(
                part, bank, intersection, mode, reach, own_intersection_only=own_intersection_only
            )
            for part in (selection.parts or (selection,))
        ]
        k_selected, k_used, dropped = (sum(o[i] for o in own) for i in (2, 3, 4))
        results = [o[0] for o in own if o[0] is not None]
        if results:
            result = results[0] if len(results) == 1 else UnionResult(tuple(results))
            if selection.coarser is not None:
                step, why = selection.coarser
                return Outcome(
                    f"{FALLBACK_COARSER}:{step}", why, result, k_selected, k_used, dropped
                )
            return Outcome(OK, None, result, k_selected, k_used, dropped)
        reason = own[0][1]
    history, _ = bank.history(bank.of_intersection(intersection), mode)
    if len(history):
        result, error = _try(reach, history)
        if result is not None:
            return Outcome(
                f"{FALLBACK_HISTORY}:{reason}", reason, result, k_selected, len(history), dropped
            )
    return Outcome(f"{FALLBACK_PHYSICS}:{reason}", reason, None, k_selected, 0, dropped)


def _own_sets(
    selection: Selection,
    bank: HistoryBank,
    intersection: str,
    mode: str,
    reach: Callable[[np.ndarray], ReachabilityResult],
    *,
    own_intersection_only: bool,
) -> tuple[ReachabilityResult | None, str | None, int, int, int]:
    """Step 1 of the chain for one selection: (sets or None, the reason for none, chunks
    selected, used, dropped for lack of continuation rows)."""
    index = np.asarray(selection.index if selection.index is not None else [], dtype=np.int64)
    rotation = selection.rotation
    if own_intersection_only and len(index):
        keep = bank.intersection[index] == intersection
        index = index[keep]
        rotation = None if rotation is None else np.asarray(rotation)[keep]
    k_selected = len(index)
    if rotation is not None:
        rotation = (
            np.asarray(rotation)[bank.has_continuation[index]]
            if mode == "continuation"
            else rotation
        )
    history, dropped = bank.history(index, mode, rotation)  # turned as it is read
    if len(history) == 0:
        reason = "no_continuation" if dropped else "no_data"
        if own_intersection_only and not len(bank.of_intersection(intersection)):
            reason = NO_OWN_HISTORY
        return None, reason, k_selected, 0, dropped
    result, reason = _try(reach, history)
    return result, reason, k_selected, len(history) if result is not None else 0, dropped
