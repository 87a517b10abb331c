"""One prediction: a method's selection, the fallback chain and the reachability core for one
pedestrian; with a truth, its row of ``reachable_sets`` (the evaluation), without, its sets (the
predictor)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from ped_pipeline.reachability import ReachabilityResult, Zonotope, reachable_sets

from .context import FoldContext, InstanceInfo, Selector
from .fallback import OK, Outcome, run_chain
from .history import anchor_on_pedestrian
from .physics import physics_sets
from .rows import centre_error, result_row, set_metrics
from .unions import UNION_PARTS, SetUnion, UnionResult

# What the physics bound gives an instance: area (S,), inclusion (S,), gauge (S,), R₀ … R_S or None,
# the distance of its centres to the truth (S,).
Bound = tuple[np.ndarray, np.ndarray, np.ndarray, list[Zonotope] | None, np.ndarray]
# A reachability core: (history (K, L, 4) as the chain hands it, p₀) → R_0 … R_steps.
Core = Callable[[np.ndarray, np.ndarray], ReachabilityResult]


def choose(
    info: InstanceInfo, ctx: FoldContext, select: Selector, steps: int, core: Core | None = None
) -> Outcome:
    """A method's outcome for one pedestrian: its selection, then the fallback chain with the
    reachability core (R_0 … R_steps with the fold's options, from p₀). The one path of the
    evaluation (:func:`predict`) and of the predictor (:func:`deliver`). ``core``: another core
    for the same sets (the predictor's frames defer it, to compute a frame's sets together)."""
    selection = select(info, ctx)

    def reach(history: np.ndarray) -> ReachabilityResult:
        if ctx.settings.input_anchor == "pedestrian":  # after rotation (run_chain)
            v0 = info.v0 if info.v0_sets is None else info.v0_sets
            history = anchor_on_pedestrian(
                history, v0, input_definition=ctx.options.input_definition, dt=ctx.options.dt
            )
        if core is not None:
            return core(history, info.p0)
        return reachable_sets(history, info.p0, steps=steps, options=ctx.options)

    return run_chain(
        selection,
        ctx.bank,
        info.intersection,
        ctx.settings.history,
        reach,
        own_intersection_only=ctx.options.frame == "absolute",
    )


# The sets R_0 … R_S an answer reads: a reachability result's arrays as they are (answers read
# them without building zonotopes), or the sets one by one (a union's, the physics box's).
Delivered = ReachabilityResult | list[Zonotope] | list[SetUnion]


def delivered_sets(result: ReachabilityResult | UnionResult) -> Delivered:
    """The sets of a chain's result as answers read them: a reachability result itself, a
    union's sets R_0 … R_S."""
    return result if isinstance(result, ReachabilityResult) else result.sets


def deliver(
    info: InstanceInfo, ctx: FoldContext, select: Selector | None, steps: int, a_max: float
) -> tuple[Outcome, Delivered]:
    """A pedestrian's sets R_0 … R_steps without a truth (:data:`Delivered`): :func:`choose`, and
    the physics bound's sets (``a_max``) where the chain ends there; ``select`` None is the
    physics bound itself."""
    if select is None:
        return Outcome(OK, None, None, 0, 0, 0), physics_sets(
            info, a_max, steps, ctx.options, ctx.settings
        )
    outcome = choose(info, ctx, select, steps)
    if outcome.result is not None:
        return outcome, delivered_sets(outcome.result)
    return outcome, physics_sets(info, a_max, steps, ctx.options, ctx.settings)


def predict(
    info: InstanceInfo,
    method: str,
    ctx: FoldContext,
    truth: np.ndarray,
    physics: Bound,
    *,
    select: Selector,
) -> dict:
    """One row of ``reachable_sets``: a method's prediction for one instance, with fallbacks.

    ``physics``: (area (S,), inclusion (S,), gauge (S,), R₀ … R_S or None, centre error (S,)) of the physics bound
    for this instance, used when the chain ends there. With sets given (``keep_sets``), the row's ``sets``
    holds the zonotopes R₀ … R_S the method delivered. A union's row (:mod:`.unions`) also holds
    its parts of R_1 … R_S (:data:`~.unions.UNION_PARTS`), for its calibrated area.
    """
    start = time.perf_counter()
    outcome = choose(info, ctx, select, len(truth))
    if outcome.result is not None:
        area, inside, gauge = set_metrics(outcome.result, truth)
        error = centre_error(outcome.result, truth)
        t_cols, w_share = outcome.result.T, outcome.result.residual_share
        sets = outcome.result.sets if physics[3] is not None else None
    else:
        area, inside, gauge, sets, error = physics
        t_cols, w_share = 0, math.nan
    row = result_row(
        info,
        method,
        status=outcome.status,
        reason=outcome.reason,
        k_selected=outcome.k_selected,
        k_used=outcome.k_used,
        dropped=outcome.dropped,
        t_cols=t_cols,
        w_share=w_share,
        area=area,
        inside=inside,
        gauge=gauge,
        centre_error=error,
        seconds=time.perf_counter() - start,
    )
    if isinstance(outcome.result, UnionResult):
        row[UNION_PARTS] = outcome.result.encoded(len(truth))
    return row if sets is None else {**row, "sets": list(sets)}


def predict_instance(
    fold: tuple[FoldContext, dict[str, Selector]],
    task: tuple[InstanceInfo, np.ndarray, Bound],
) -> list[dict]:
    """Every method's row of one instance (``task``: info, truth, physics bound) in a fold
    (context, selectors by method): the task of the map over instances (``parallel``)."""
    ctx, selectors = fold
    info, truth, bound = task
    return [
        predict(info, name, ctx, truth, bound, select=select) for name, select in selectors.items()
    ]
