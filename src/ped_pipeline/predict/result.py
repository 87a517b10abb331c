"""What the predictor answers: per pedestrian and method, the reachable sets R_1 … R_48 and how
they were chosen (docs/predict.md, "JSON answer"). A union method's set at a step is the union of
convex parts (``selection.unions``): its answer lists the parts."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ped_pipeline.reachability import ReachabilityResult, Zonotope
from ped_pipeline.reachability.zonotope import (
    area_2d,
    sorted_directions_batch,
    stack_2d,
    vertices_2d,
)
from ped_pipeline.selection.unions import SetUnion, union_areas

UNCALIBRATED = "uncalibrated"  # raw sets, asked for (``level="none"``)
# Raw sets because the run has no λ table (its calibration found no validation or test instances).
NO_CALIBRATION_TABLE = "uncalibrated: this run has no calibration table"
# The version of the JSON answer's schema (docs/predict.md, "JSON answer"): 2 added the union
# methods' answers (sets of parts) and this field.
SCHEMA_VERSION = 2


@dataclass(frozen=True)
class StepSet:
    """R_k: the zonotope k steps (t = k·dt s) after the last observed sample, or, for a union
    method, the union of its parts (:class:`~ped_pipeline.selection.unions.SetUnion`)."""

    step: int
    t: float
    zonotope: Zonotope | SetUnion

    @property
    def parts(self) -> tuple[Zonotope, ...]:
        """The convex parts of the set (one for a zonotope)."""
        z = self.zonotope
        return z.parts if isinstance(z, SetUnion) else (z,)

    @property
    def vertices(self) -> np.ndarray:
        """Polygon vertices in order (counter-clockwise, from :meth:`Zonotope.vertices`); of a
        union, every part's vertices one after the other (its extent; :attr:`outlines` draws)."""
        return np.vstack(self.outlines)

    @property
    def outlines(self) -> list[np.ndarray]:
        """Each part's polygon vertices in order."""
        return [z.vertices() for z in self.parts]

    @property
    def area(self) -> float:
        """Exact area (of a union: the union's, overlaps once)."""
        return self.zonotope.area()


class StepSets(Sequence[StepSet]):
    """R_1 … R_S of an answer kept as arrays: a reachability result's centres (S, 2) and
    generators (S, 2, q) (zero columns past ``counts``), each R_k scaled by λ_k about its centre
    (``scale`` (S,); None: raw). A :class:`StepSet` is built when read; the JSON answer of many
    answers reads the arrays (:func:`answers_as_dicts`)."""

    __slots__ = ("centers", "counts", "dt", "generators", "scale")

    def __init__(
        self,
        centers: np.ndarray,
        generators: np.ndarray,
        counts: np.ndarray,
        scale: np.ndarray | None,
        dt: float,
    ) -> None:
        self.centers, self.generators, self.counts = centers, generators, counts
        self.scale, self.dt = scale, dt

    def __len__(self) -> int:
        return len(self.centers)

    def __getitem__(self, index):  # noqa: ANN001, ANN204 (an int or a slice, as a tuple's)
        if isinstance(index, slice):
            return tuple(self[i] for i in range(*index.indices(len(self))))
        k = range(len(self))[index]  # negative indices; IndexError past the end
        g = self.generators[k, :, : self.counts[k]]
        if self.scale is not None:
            g = self.scale[k] * g
        return StepSet(k + 1, (k + 1) * self.dt, Zonotope._trusted(self.centers[k], g))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centres (S, 2), the scaled generators (S, 2, q) (zero past each count) and counts."""
        g = self.generators
        if self.scale is not None:
            real = np.arange(g.shape[2])[None, :] < self.counts[:, None]
            g = np.where(real[:, None, :], self.scale[:, None, None] * g, 0.0)
        return self.centers, g, self.counts


def step_sets(
    sets: ReachabilityResult | Sequence[Zonotope | SetUnion],
    scale: np.ndarray | None,
    steps: int,
    dt: float,
) -> Sequence[StepSet]:
    """R_1 … R_steps of an answer, R_k scaled by λ_k = ``scale[k − 1]`` (None: raw): of a
    reachability result as :class:`StepSets`, of sets R_0 … R_S (a union's, the physics box's)
    as StepSet objects one by one."""
    if isinstance(sets, ReachabilityResult):
        return StepSets(
            sets.centers[1 : steps + 1],
            sets.generators[:steps],
            sets.counts[:steps],
            None if scale is None else np.asarray(scale, dtype=np.float64)[:steps],
            dt,
        )
    return tuple(
        StepSet(k, k * dt, scaled(z, scale, k)) for k, z in enumerate(sets[1 : steps + 1], start=1)
    )


def scaled(
    zonotope: Zonotope | SetUnion, lambdas: np.ndarray | None, k: int
) -> Zonotope | SetUnion:
    """R_k scaled by λ_k about its centre, a union's parts each about its own."""
    if lambdas is None:
        return zonotope
    if isinstance(zonotope, SetUnion):
        return zonotope.scaled(lambdas[k - 1])
    return Zonotope._trusted(zonotope.center, lambdas[k - 1] * zonotope.generators)


@dataclass(frozen=True)
class MethodPrediction:
    """One method's answer for one pedestrian.

    Attributes:
        pedestrian, intersection: the pedestrian's id and the intersection its history is of.
        method: the selection method (``transformer_clusters`` …, or ``physics``).
        status: ``ok``, ``fallback_history:<reason>`` or ``fallback_physics:<reason>``.
        fallback_reason: why it fell back (None when ``ok``).
        clusters: the chosen cluster(s) (cluster methods; empty where none was chosen).
        distance: the query's distance to the nearest member of the first cluster (cluster
            methods), else None.
        k: history chunks the sets were computed from (0 for the physics bound).
        T: transition columns of the data-driven model (0 for the physics bound).
        level: the coverage level the sets are calibrated to, or None (raw sets).
        calibration: how λ was applied (``calibrated to 0.95 (split conformal, fold all)``, or
            ``fold validation`` for a run without CV), ``uncalibrated`` (raw sets asked for) or
            :data:`NO_CALIBRATION_TABLE`.
        sets: R_1 … R_S.
        fold: the λ table's fold applied (``all`` with CV, ``validation`` without), or None.
        new_intersection: the run has no history of the intersection (named by the caller):
            methods needing own history fell back, relative-frame methods and the box predict.
        frame_flag: in an answer of :meth:`Predictor.predict_frame`, why this pedestrian got the
            calibrated physics box instead of the method's sets: ``short_past`` (less past than
            the observed window) or ``deadline`` (not reached by ``deadline_ms``); None: not
            flagged (docs/predict.md, "Frames").
        context: the pedestrian's context at prediction time (region, crosswalk arm and the
            distance to its far end, the live signal state and age, motion, time standing;
            docs/predict.md, "Context"), or None where the predictor has none (older folders).
        union: the method answers unions of parts (a cluster method with ``union: true``): each
            set is a :class:`~ped_pipeline.selection.unions.SetUnion` where the method's own
            clusters gave it (a fallback's set is one zonotope), and the JSON and GeoJSON answers
            list parts.
    """

    pedestrian: str
    intersection: str
    method: str
    status: str
    fallback_reason: str | None
    clusters: tuple[int, ...]
    distance: float | None
    k: int
    T: int
    level: float | None
    calibration: str
    sets: Sequence[StepSet]
    fold: str | None = None
    new_intersection: bool = False
    frame_flag: str | None = None
    context: dict[str, Any] | None = None
    union: bool = False

    def to_dict(self, with_sets: bool = True, vertices: bool = True) -> dict[str, Any]:
        """The JSON answer (docs/predict.md, "JSON answer"); ``vertices=False``: each set by its
        centre and generators only (the compact answer)."""
        if with_sets:
            return answers_as_dicts([self], vertices)[0]
        out = {
            "schema_version": SCHEMA_VERSION,
            "pedestrian": self.pedestrian,
            "intersection": self.intersection,
            "method": self.method,
            "status": self.status,
            "fallback_reason": self.fallback_reason,
            "clusters": list(self.clusters),
            "distance": None
            if self.distance is None or not math.isfinite(self.distance)
            else self.distance,
            "K": self.k,
            "T": self.T,
            "level": self.level,
            "fold": self.fold,
            "calibration": self.calibration,
            "new_intersection": self.new_intersection,
            "union": self.union,
        }
        if self.frame_flag is not None:  # answers without a flag keep their format
            out["frame_flag"] = self.frame_flag
        if self.context is not None:  # unknown numbers as null (JSON has no NaN)
            out["context"] = {
                k: None if isinstance(v, float) and not math.isfinite(v) else v
                for k, v in self.context.items()
            }
        return out


def answers_as_dicts(
    answers: Sequence[MethodPrediction], vertices: bool = True
) -> list[dict[str, Any]]:
    """:meth:`MethodPrediction.to_dict` of many answers, the areas and vertices of all their sets
    in one batched call each (a frame's answers: ~1,500 sets). Each set: ``step``, ``t``,
    ``center``, ``generators``, ``vertices`` and its exact ``area``; ``vertices=False`` (the
    compact answer): no vertices, and the generators are the set's distinct directions (parallel
    ones summed: the same zonotope in a few columns, the vertices follow from them). A union
    method's set: ``step``, ``t``, the union's exact ``area`` and ``parts``, each part as a set
    above (``center``, ``generators``, ``vertices``, ``area``)."""
    centers, generators, counts = _stacked_sets(answers)
    areas = area_2d(generators).tolist()
    outlines = vertices_2d(centers, generators) if vertices and len(centers) else None
    if not vertices:  # the set's distinct directions: parallel generators summed, zeros left out
        merged, kept = sorted_directions_batch(generators)
        directions = [merged[i, :, :n].tolist() for i, n in enumerate(kept.tolist())]
    center_lists, counts = centers.tolist(), counts.tolist()
    unions = [s.parts for a in answers if a.union for s in a.sets]
    union_area = iter(union_areas(unions).tolist() if unions else [])
    out, at = [], 0
    for answer in answers:
        entry = answer.to_dict(with_sets=False)
        sets = []
        for step, t, n_parts in _layout(answer):
            parts = []
            for _ in range(n_parts):
                part = {
                    "center": center_lists[at],
                    "generators": generators[at, :, : counts[at]].tolist()
                    if vertices
                    else directions[at],
                }
                if outlines is not None:
                    part["vertices"] = outlines[at].tolist()
                part["area"] = areas[at]
                parts.append(part)
                at += 1
            if answer.union:
                sets.append({"step": step, "t": t, "area": next(union_area), "parts": parts})
            else:
                sets.append({"step": step, "t": t, **parts[0]})
        entry["sets"] = sets
        out.append(entry)
    return out


def _layout(answer: MethodPrediction) -> list[tuple[int, float, int]]:
    """Step, t and number of convex parts of each set of an answer (without building the sets
    of :class:`StepSets`)."""
    if isinstance(answer.sets, StepSets):
        return [(k, k * answer.sets.dt, 1) for k in range(1, len(answer.sets) + 1)]
    return [(s.step, s.t, len(s.parts)) for s in answer.sets]


def _stacked_sets(answers: Sequence[MethodPrediction]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The centres (N, 2), generators (N, 2, q) (zero columns as padding) and generator counts
    (N,) of every convex part of every set of ``answers``, in order: arrays kept as arrays
    (:class:`StepSets`), other sets stacked."""
    blocks = []
    for answer in answers:
        if isinstance(answer.sets, StepSets):
            blocks.append(answer.sets.arrays())
        else:
            parts = [z for s in answer.sets for z in s.parts]
            c, g = stack_2d(parts)
            blocks.append((c, g, np.array([z.n_generators for z in parts], dtype=np.int64)))
    if not blocks:
        return np.zeros((0, 2)), np.zeros((0, 2, 0)), np.zeros(0, dtype=np.int64)
    width = max(g.shape[2] for _, g, _ in blocks)
    generators = np.zeros((sum(len(c) for c, _, _ in blocks), 2, width))
    at = 0
    for _, g, _ in blocks:  # one copy per answer
        generators[at : at + len(g), :, : g.shape[2]] = g
        at += len(g)
    centers = np.concatenate([c for c, _, _ in blocks])
    return centers, generators, np.concatenate([n for _, _, n in blocks])
