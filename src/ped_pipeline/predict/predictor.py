"""The predictor: a finished run's fitted state, and the sets of new pedestrians (docs/predict.md).

:class:`Predictor` holds the history bank of the run's evaluation (train + validation tracks), the
method table built from the run's products exactly as the evaluation builds it
(``selection.clusters.cluster_resources`` → ``selection.methods.methods``), prepared once for
that history (``engine.prepare_fold``), the encoder for the transformer query, the regions, the
physics bound's a_max, the λ table, the run's level (``predict.level``) and its default method
(the smallest calibrated mean area on its train + validation tracks, ``default_method.json``).
:meth:`Predictor.predict` runs, per pedestrian and method, the evaluation's own path: the
method's selector, the fallback chain (``selection.fallback``) and
``reachability.reachable_sets`` (``engine.deliver``), then scales R_k by λ_k of the level.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import shapely
import torch
from shapely.geometry import shape

from ped_pipeline.encoder import Normaliser, TrajectoryEncoder, embed_raw_chunks
from ped_pipeline.encoder.embed import EmbedSettings, inference_model
from ped_pipeline.evaluation.adaptive import ADAPTIVE_SUFFIX, DifficultyModel, difficulty_features
from ped_pipeline.evaluation.calibration import PREDICTOR_FOLDS, CalibrationSettings
from ped_pipeline.evaluation.context_coverage import GROUP, GROUP_SEPARATOR
from ped_pipeline.evaluation.settings import EvaluationSettings
from ped_pipeline.forecast import Forecast
from ped_pipeline.selection.clusters import (
    SPACE_OF,
    TRANSFORMER,
    MethodState,
    VectorTable,
    cluster_resources,
    nearest_clusters,
)
from ped_pipeline.selection.context import FoldContext, InstanceInfo, Method
from ped_pipeline.selection.context_clusters import ContextState, context_resources
from ped_pipeline.selection.engine import deliver, prepare_fold
from ped_pipeline.selection.fallback import OK, Outcome
from ped_pipeline.selection.history import HistoryBank, heading
from ped_pipeline.selection.learned_centre import bank_forecast
from ped_pipeline.selection.methods import methods as method_table
from ped_pipeline.selection.oracle import UNAVAILABLE, label_chunk_values
from ped_pipeline.selection.physics import physics_sets
from ped_pipeline.selection.prediction import Delivered
from ped_pipeline.selection.regions import Regions
from ped_pipeline.selection.settings import (
    CONTEXT,
    LABELING,
    LEARNED_CENTRE,
    PHYSICS,
    ReachabilityConfig,
)
from ped_pipeline.trajectories import FEATURES
from ped_pipeline.trajectories.context import UNKNOWN, ContextMap, ContextSettings, live_context

from .bundle import PredictorBundle, read_bundle
from .observed import Observed, PredictInputError, QuerySettings, as_observed
from .result import NO_CALIBRATION_TABLE, UNCALIBRATED, MethodPrediction, step_sets
from .settings import PredictSettings

logger = logging.getLogger(__name__)

# The default method of a predictor folder that records none (written before the default was
# chosen per run): the method the predictor answered with before.
DEFAULT_METHOD = TRANSFORMER
RAW = "none"  # ``level="none"``: the sets as computed, uncalibrated
# A pedestrian farther than this from every chunk of an intersection's history (and its regions)
# is "far outside" it (m): more than a crossing's width beyond anywhere people were recorded.
FAR_OUTSIDE_M = 50.0
MODEL_NAME = "reachable_sets_predictor"  # the MLflow model's name (model/ holds the encoder)


@dataclass
class Predictor:
    """Inference from a finished run (build it with :meth:`from_bundle`, :meth:`from_folder`,
    :meth:`from_project` or :meth:`from_run`).

    Attributes:
        context: the evaluation's fold context for the run's history, every method prepared.
        table: the method table (selection methods by name; ``physics`` is the engine's own).
        encoder, normaliser: the transformer query (None: ``transformer_clusters`` falls back).
        regions: intersection → regions as GeoJSON (the plot, the folder).
        region_shapes: the same, parsed once (the oracle labels of ``labeling``).
        a_max: the physics bound's acceleration (m/s²).
        lambdas: the λ table (method, level, step, fold, lambda), or None: uncalibrated.
        intersections: every intersection the run knows (history, regions or configuration).
        extents: per intersection with history or regions, (xmin, ymin, xmax, ymax) in metres.
        steps: sets per pedestrian (R_1 … R_steps).
        level: the run's level (``predict.level``): what ``predict(level=None)`` answers at.
        default_method: what ``predict(methods=None)`` answers with: the run's choice (the
            smallest calibrated mean area at ``level`` on its train + validation tracks), or
            :data:`DEFAULT_METHOD` for a folder that records none (``default_recorded`` False).
        default_choice: the table the choice was made from (method, level, mean_area, …), or None.
        ingest: how the run derived its chunks' velocities and accelerations (``ingest``): the
            query's are derived alike; a folder that records none was made from the dataset's
            columns (``kinematics: dataset``). Also the query's observed window: the run's
            ``chunking.chunk_length`` rows at its dt (a folder that records none: 50).
        context_settings, context_maps: how each pedestrian's live context is derived (the run's
            ``context`` parameters; each intersection's regions), as the run's ``chunk_context``.
        mondrian: the run's Mondrian λ table (``calibration.mondrian``: λ per context group,
            ``mondrian_calibration``), or None: one pooled λ per method and step.
        mondrian_columns: the context columns whose values make a Mondrian group.
        forecast: ``learned_centre``'s forecast, fitted on the run's history (train + validation
            tracks) as the evaluation fits it on a fold's bank; None when the run has no
            ``learned_centre`` (then the method is not served).
        difficulty: the run's locally adaptive calibration (``calibration.adaptive``): the
            difficulty model for new pedestrians; every method is then also served as
            ``<method>_adaptive``, its sets scaled by λ_k × the pedestrian's d_k(x) (None: off).
    """

    context: FoldContext
    table: dict[str, Method]
    encoder: TrajectoryEncoder | None
    normaliser: Normaliser | None
    regions: dict[str, Any]
    region_shapes: dict[str, Regions]
    a_max: float
    lambdas: pd.DataFrame | None
    intersections: tuple[str, ...]
    extents: dict[str, np.ndarray]
    steps: int
    embed_batch_size: int = 256
    level: float = PredictSettings.__dataclass_fields__["level"].default
    default_method: str = DEFAULT_METHOD
    default_recorded: bool = False
    default_choice: pd.DataFrame | None = None
    ingest: QuerySettings = field(default_factory=QuerySettings)
    context_settings: ContextSettings = field(default_factory=ContextSettings)
    context_maps: dict[str, ContextMap] = field(default_factory=dict)
    mondrian: pd.DataFrame | None = None
    mondrian_columns: tuple[str, ...] = ()
    forecast: Forecast | None = None
    difficulty: DifficultyModel | None = None
    _lambda_cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __deepcopy__(self, memo: dict) -> Predictor:
        # Read-only once built (Annoy indexes cannot be copied): copies share it. kedro-mlflow
        # deep-copies its catalog, with this predictor in it, on every request.
        return self

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_bundle(cls, bundle: PredictorBundle) -> Predictor:
        """Build the fitted state from a run's products (:class:`~.bundle.PredictorBundle`)."""
        params = bundle.parameters
        config = ReachabilityConfig.from_params(params["reachability"])
        evaluation = EvaluationSettings.from_params(params.get("evaluation") or {})
        chunks = bundle.history_chunks
        labels = chunks.drop_duplicates("chunk_id").set_index("chunk_id")["label"]
        bank = HistoryBank.from_chunks(chunks.drop(columns="label"), None, labels)
        embeddings = bundle.history_embeddings
        if embeddings is None and bundle.transformer_index is not None:
            d = bundle.transformer_index.dimension
            embeddings = pd.DataFrame(
                {"chunk_id": pd.Series(dtype=str), **{f"e{i}": [] for i in range(d)}}
            ).astype({f"e{i}": np.float64 for i in range(d)})
        resources = cluster_resources(
            method_params=evaluation.cluster_methods,
            cluster_params=params["cluster"],
            embeddings=embeddings,
            raw_standardiser=bundle.raw_standardiser,
            raw_index=bundle.raw_index,
            transformer_index=bundle.transformer_index,
            track_split=None,
            cv_folds=None,
        )
        context_methods = context_resources(
            resources, evaluation.context_clusters, bundle.history_context
        )
        table = method_table(resources, context_methods)
        selection = replace(config.selection, progress=False, n_jobs=1)
        context = prepare_fold(
            FoldContext(fold=0, bank=bank, settings=selection, options=config.options), table
        )
        forecast = None
        if LEARNED_CENTRE in selection.methods:  # as the evaluation: fitted on the history bank
            forecast = bank_forecast(bank, int(selection.steps), selection, config.options.dt)
        extents = _extents(bank, bundle.regions)
        known = set(extents) | set(bundle.regions) | set(params.get("intersections") or ())
        choice = bundle.default_method
        if choice is None:
            logger.warning(
                "this predictor folder records no default method (written before the default "
                "was chosen per run): methods=None answers with %s; rerun the training run for "
                "the smallest calibrated method",
                DEFAULT_METHOD,
            )
        return cls(
            context=context,
            table=table,
            # the encoder's packed inference copy, made once here, not per request
            encoder=None if bundle.encoder is None else inference_model(bundle.encoder),
            normaliser=None
            if bundle.normalisation is None
            else Normaliser.from_dict(bundle.normalisation),
            regions=bundle.regions,
            region_shapes={name: Regions.from_geojson(c) for name, c in bundle.regions.items()},
            a_max=float(bundle.a_max),
            lambdas=bundle.calibration,
            intersections=tuple(sorted(known)),
            extents=extents,
            steps=int(selection.steps),
            embed_batch_size=EmbedSettings.from_params(params.get("embed")).batch_size,
            level=PredictSettings.from_params(params.get("predict")).level,
            default_method=DEFAULT_METHOD if choice is None else str(choice["method"]),
            default_recorded=choice is not None,
            default_choice=None if choice is None else pd.DataFrame(choice["table"]),
            ingest=QuerySettings.of_run(params, config.options.dt),
            context_settings=ContextSettings.from_params(params.get("context") or {}),
            context_maps={name: ContextMap.from_geojson(c) for name, c in bundle.regions.items()},
            mondrian=bundle.mondrian_calibration,
            mondrian_columns=tuple(
                CalibrationSettings.from_params(params.get("calibration") or {}).mondrian or ()
            ),
            forecast=forecast,
            difficulty=bundle.difficulty,
        )

    @classmethod
    def from_folder(cls, folder: str | Path) -> Predictor:
        """From a predictor folder (``data/07_model_output/predictor`` of a run, or an MLflow model's
        ``artifacts/predictor``), or from a downloaded MLflow model folder (with ``MLmodel``)."""
        root = Path(folder)
        if (root / "MLmodel").is_file():
            return cls.from_model(str(root))
        return cls.from_bundle(read_bundle(root))

    @classmethod
    def from_project(cls, project: str | Path = ".", env: str | None = None) -> Predictor:
        """From a project's data folder: the predictor folder of its last run (``kedro run``)."""
        from ped_pipeline.predict.project import predictor_folder

        return cls.from_folder(predictor_folder(project, env))

    @classmethod
    def from_model(cls, uri: str) -> Predictor:
        """From any MLflow model URI of the run's predictor model (``runs:/<run>/<name>``,
        ``models:/<id>``, ``models:/<name>/<version>``, or a local model folder)."""
        import mlflow

        model = mlflow.pyfunc.load_model(uri).unwrap_python_model()
        return model.loaded_catalog.load("predictor")

    @classmethod
    def from_run(cls, run_id: str, name: str = MODEL_NAME) -> Predictor:
        """From a finished MLflow run (the tracking URI of the environment, e.g.
        ``MLFLOW_TRACKING_URI``): its logged model ``name``."""
        return cls.from_model(f"runs:/{run_id}/{name}")

    def input_example(self) -> pd.DataFrame | None:
        """A request this predictor answers: the observed samples of the history's first complete
        chunk, in the run's own coordinates and intersection (the MLflow model's input example);
        None without history."""
        bank = self.context.bank
        complete = np.flatnonzero(np.isfinite(bank.matched).all(axis=(1, 2)))
        if not len(complete):
            return None
        first = int(complete[0])
        example = pd.DataFrame(bank.matched[first], columns=list(FEATURES))
        example.insert(0, "intersection", str(bank.intersection[first]))
        example.insert(0, "pedestrian", "example")
        return example

    # ------------------------------------------------------------------ inference
    @property
    def methods(self) -> tuple[str, ...]:
        """Every method this predictor answers (the physics bound included)."""
        plain = (*self.table, PHYSICS, *((LEARNED_CENTRE,) if self.forecast is not None else ()))
        if self.difficulty is None:
            return plain
        return (*plain, *(f"{name}{ADAPTIVE_SUFFIX}" for name in plain))

    def base_method(self, name: str) -> str:
        """The method whose sets an answer of ``name`` scales: ``name`` itself, or for
        ``<method>_adaptive`` (a run with adaptive calibration) ``<method>``."""
        if self.difficulty is not None and name.endswith(ADAPTIVE_SUFFIX):
            return name[: -len(ADAPTIVE_SUFFIX)]
        return name

    def _difficulties(
        self, infos: Sequence[InstanceInfo], names: Sequence[str]
    ) -> np.ndarray | None:
        """d_1 … d_S (B, S) of every pedestrian (the run's difficulty model on the features of
        its observed window and live context, as the evaluation's on a chunk's), or None when no
        ``<method>_adaptive`` is asked."""
        if not any(self.base_method(name) != name for name in names):
            return None
        ids = [info.chunk_id for info in infos]
        context = pd.DataFrame(
            [{**(info.context or {}), "chunk_id": info.chunk_id} for info in infos]
        )
        features = difficulty_features(
            pd.DataFrame({"instance_id": ids, "chunk_id": ids}),
            {info.chunk_id: info.past for info in infos},
            context,
            self.difficulty.settings,
            self.context.options.dt,
        )
        return self.difficulty.predict(features)[:, : self.steps]

    @property
    def levels(self) -> tuple[float, ...]:
        """The coverage levels of the λ table (empty: uncalibrated)."""
        if self.lambdas is None:
            return ()
        return tuple(sorted(float(v) for v in self.lambdas["level"].unique()))

    @property
    def calibrated(self) -> bool:
        """Whether the run has a λ table (without one every answer is raw, and says so)."""
        return self.lambdas is not None

    def has_history(self, intersection: str) -> bool:
        """Whether the run's history holds chunks of ``intersection`` (else it is new to it)."""
        return bool(len(self.context.bank.of_intersection(intersection)))

    def predict(
        self,
        observed: Any,
        intersection: str | None = None,
        methods: Sequence[str] | str | None = None,
        level: float | str | None = None,
    ) -> list[MethodPrediction]:
        """The sets of each pedestrian of ``observed`` by each method, R_1 … R_48.

        Args:
            observed: one pedestrian or a batch (see :func:`~.observed.as_observed`: samples
                ``x y vx vy ax ay`` at 10 Hz, the last 50 used; or raw ``x y t``).
            intersection: where they walk (None: each one's own ``intersection``, else inferred
                from the position). Any name is served: at an intersection the run has no
                history of, the methods that need its history fall back (status and reason say
                so) and the answers say ``new_intersection``.
            methods: names from :attr:`methods` (default: :attr:`default_method`, the run's
                smallest calibrated method).
            level: a coverage level of the λ table (e.g. 0.99): R_k scaled by λ_k about its
                centre; None: the run's level (:attr:`level`, ``predict.level``); ``"none"``:
                the sets as computed (uncalibrated). Without a λ table every answer is raw and
                says so (:data:`~.result.NO_CALIBRATION_TABLE`).

        Returns:
            One :class:`MethodPrediction` per pedestrian × method, pedestrian-major.
        """
        batch = [
            o
            if o.intersection is not None or intersection is None
            else replace(o, intersection=intersection)
            for o in as_observed(observed, intersection, settings=self.ingest)
        ]
        names = self._methods(methods)
        lambdas, calibration = self._lambdas(names, level)
        where = [self._intersection(o) for o in batch]
        bases = [self.base_method(name) for name in names]
        infos = self._infos(batch, where, labelled=LABELING in bases)
        ctx = self._with_queries(infos, bases)
        difficulty = self._difficulties(infos, names)
        return [
            self._answer(
                obs,
                info,
                name,
                ctx,
                lambdas,
                calibration,
                None if difficulty is None else difficulty[i],
            )
            for i, (info, obs) in enumerate(zip(infos, batch, strict=True))
            for name in names
        ]

    def _answer(  # noqa: PLR0913, PLR0917 (one argument per part of the answer)
        self,
        obs: Observed,
        info: InstanceInfo,
        name: str,
        ctx: FoldContext,
        lambdas: Mapping[str, np.ndarray],
        calibration: Calibration,
        difficulty: np.ndarray | None = None,
    ) -> MethodPrediction:
        """One method's answer for one pedestrian: the evaluation's path (``engine.deliver``),
        R_k scaled by the method's λ_k (× ``difficulty`` d_k for ``<method>_adaptive``),
        labelled with the calibration and the place."""
        base = self.base_method(name)
        outcome, sets = self._deliver(info, base, ctx)
        return self._answer_of(
            obs,
            info,
            name,
            outcome,
            sets,
            self._assignment(base, info, ctx),
            lambdas,
            calibration,
            difficulty=None if base == name else difficulty,
        )

    def _deliver(
        self, info: InstanceInfo, name: str, ctx: FoldContext
    ) -> tuple[Outcome, Delivered]:
        """A method's outcome and sets R_0 … R_S for one pedestrian: ``engine.deliver`` (a
        selection method, or the physics bound), or ``learned_centre``'s box on its forecast
        (``physics_sets`` along the forecast path, as the evaluation's fold bounds)."""
        if name == LEARNED_CENTRE:
            path = self.forecast.predict(info.past[None, :, :2])[0]
            sets = physics_sets(info, self.a_max, self.steps, ctx.options, ctx.settings, path=path)
            return Outcome(OK, None, None, 0, 0, 0), sets
        select = None if name == PHYSICS else self.table[name].select
        return deliver(info, ctx, select, self.steps, self.a_max)

    def _answer_of(  # noqa: PLR0913, PLR0917 (one argument per part of the answer)
        self,
        obs: Observed,
        info: InstanceInfo,
        name: str,
        outcome: Outcome,
        sets: Delivered,
        assignment: tuple[tuple[int, ...], float | None],
        lambdas: Mapping[str, np.ndarray],
        calibration: Calibration,
        frame_flag: str | None = None,
        calibrated_as: str | None = None,
        difficulty: np.ndarray | None = None,
    ) -> MethodPrediction:
        """The answer from a computed outcome and its sets R_0 … R_S (the one builder of answers:
        :meth:`predict` and the frame path alike): R_k scaled by λ_k of ``calibrated_as`` (default
        the method; the physics box's answers: ``physics``), its context group's λ_k with
        Mondrian calibration, labelled. A reachability result's sets are read from its arrays
        (``step_sets``), never built as zonotopes."""
        clusters, distance = assignment
        scale, calibration = self._scale(calibrated_as or name, info, lambdas, calibration)
        if difficulty is not None and scale is not None:  # locally adaptive: λ_k·d_k(x)
            scale = scale * difficulty
            how = "adaptive: λ_k × the pedestrian's difficulty d_k(x)"
            calibration = replace(calibration, label=f"{calibration.label}; {how}")
        return MethodPrediction(
            pedestrian=obs.pedestrian,
            intersection=info.intersection,
            method=name,
            status=outcome.status,
            fallback_reason=outcome.reason,
            clusters=clusters,
            distance=distance,
            k=int(outcome.k_used),
            T=0 if outcome.result is None else int(outcome.result.T),
            level=calibration.level,
            calibration=calibration.label,
            sets=step_sets(
                sets,
                scale,
                self.steps,
                self.context.options.dt,
            ),
            fold=calibration.fold,
            new_intersection=not self.has_history(info.intersection),
            frame_flag=frame_flag,
            context=None if info.context is None else dict(info.context),
            union=self.is_union(name),
        )

    def _scale(
        self,
        name: str,
        info: InstanceInfo,
        lambdas: Mapping[str, np.ndarray],
        calibration: Calibration,
    ) -> tuple[np.ndarray | None, Calibration]:
        """λ_1 … λ_S of method ``name`` for this pedestrian, and the calibration it answers with:
        the pooled λ, or with a Mondrian table its context group's (the pooled where the group had
        too few calibration gauges or none, which the label says)."""
        pooled = lambdas.get(name)
        if self.mondrian is None or pooled is None or calibration.level is None:
            return pooled, calibration
        group = self.context_group(info.context)
        own = self._mondrian_at(calibration.level).get((group, name))
        if own is None:
            how = f"pooled λ: context group {group} has no calibration gauges"
            return pooled, replace(calibration, label=f"{calibration.label}; {how}")
        scale, fell_back = own
        how = f"Mondrian λ of context group {group}" + (
            " (the pooled λ: too few of its gauges)" if fell_back else ""
        )
        return scale, replace(calibration, label=f"{calibration.label}; {how}")

    def context_group(self, context: Mapping[str, Any] | None) -> str:
        """The Mondrian group label of a context (its ``mondrian_columns`` values joined as the
        run's ``calibration_by_context`` labels them; a missing value is ``unknown``)."""
        values = [] if context is None else [context.get(c) for c in self.mondrian_columns]
        return GROUP_SEPARATOR.join(
            UNKNOWN if v is None or (isinstance(v, float) and math.isnan(v)) else str(v)
            for v in values or [UNKNOWN] * len(self.mondrian_columns)
        )

    def _mondrian_at(self, level: float) -> dict[tuple[str, str], tuple[np.ndarray, bool]]:
        """(group, method) → (λ_1 … λ_S, whether any step fell back to the pooled λ) at ``level``
        (read once per level, as :meth:`_lambdas_at`)."""
        key = ("mondrian", level)
        if key not in self._lambda_cache:
            table = self.mondrian[self.mondrian["fold"].astype(str).isin(PREDICTOR_FOLDS)]
            at = table[np.isclose(table["level"].to_numpy(dtype=float), level)]
            self._lambda_cache[key] = {
                (str(group), str(method)): (
                    rows.sort_values("step")["lambda"].to_numpy(np.float64)[: self.steps],
                    bool(rows["fallback"].any()),
                )
                for (group, method), rows in at.groupby([GROUP, "method"], sort=False)
                if len(rows) >= self.steps
            }
        return self._lambda_cache[key]

    def is_union(self, name: str) -> bool:
        """Whether method ``name`` answers unions of parts (a cluster method with ``union:
        true``, docs/selection.md "Unions")."""
        state = self.context.state.get(name)
        return isinstance(state, MethodState) and state.settings.union

    def predict_frame(
        self,
        frame: pd.DataFrame,
        intersection: str | None = None,
        methods: Sequence[str] | str | None = None,
        level: float | None = None,
        deadline_ms: float | None = None,
    ) -> list[MethodPrediction]:
        """Every pedestrian visible at one time, in one call (docs/predict.md, "Frames").

        Args:
            frame: rows grouped by pedestrian, columns ``pedestrian``, ``t`` (s), ``x``, ``y``
                (+ optional ``vx vy ax ay`` at the run's dt, ``intersection``); each pedestrian is
                predicted from its last observed window (the run's, 50 samples for SinD).
            intersection, methods, level: as :meth:`predict`.
            deadline_ms: pedestrians not reached this long after the call began get the
                calibrated physics box, flagged ``deadline`` (and counted in the log).

        Returns:
            The answers of :meth:`predict` (equal to it for the same windows), pedestrian-major in
            the frame's order; a pedestrian with less past than the window gets the calibrated
            physics box, flagged ``short_past`` (``MethodPrediction.frame_flag``).
        """
        from .frame import predict_frame

        return predict_frame(
            self, frame, intersection, methods, level=level, deadline_ms=deadline_ms
        )

    def _methods(self, methods: Sequence[str] | str | None) -> list[str]:
        names = (
            [self.default_method]
            if methods is None
            else [methods]
            if isinstance(methods, str)
            else list(methods)
        )
        unknown = [m for m in names if m not in self.methods]
        if unknown or not names:
            raise PredictInputError(
                f"unknown method(s) {unknown or names}; this model answers {', '.join(self.methods)}"
            )
        return list(dict.fromkeys(names))

    def _lambdas(
        self, names: Sequence[str], level: float | str | None
    ) -> tuple[dict[str, np.ndarray], Calibration]:
        """λ_1 … λ_S per method at ``level`` (None: the run's; ``"none"``: no λ) from fold
        ``all`` with CV, ``validation`` without, and what the answers say about it."""
        if isinstance(level, str) and level.strip().lower() == RAW:
            return {}, Calibration(None, None, UNCALIBRATED)
        asked = self.level if level is None else _level_value(level)
        if self.lambdas is None:
            if level is not None:
                logger.warning("level=%s asked, but this run has no calibration table", level)
            return {}, Calibration(None, None, NO_CALIBRATION_TABLE)
        at = self._lambdas_at(asked)
        if at is None:
            which = "the run's level" if level is None else "level"
            raise PredictInputError(
                f"{which} {asked:g} is not calibrated in this run; calibrated levels: "
                + ", ".join(f"{v:g}" for v in self.levels)
                + ' (or level="none" for raw sets)'
            )
        fold, by_method = at
        missing = [name for name in names if name not in by_method]
        if missing:
            raise PredictInputError(
                f"method {missing[0]} has no λ at level {asked:g} in this run (calibrated: "
                f'{", ".join(sorted(by_method))}); ask level="none" for its raw sets'
            )
        return {name: by_method[name] for name in names}, Calibration(
            asked, fold, f"calibrated to {asked:g} (split conformal, fold {fold})"
        )

    def _lambdas_at(self, level: float) -> tuple[str, dict[str, np.ndarray]] | None:
        """The λ table's fold and λ_1 … λ_S of every method calibrated at ``level`` (None: not
        a level of the table); read once per level of the table (requests at the same level reuse
        it; other levels are not kept, so the cache holds at most the table's levels)."""
        if level not in self._lambda_cache:
            table = self.lambdas[self.lambdas["fold"].astype(str).isin(PREDICTOR_FOLDS)]
            at = table[np.isclose(table["level"].to_numpy(dtype=float), level)]
            if at.empty:
                return None
            by_method = {
                str(name): rows.sort_values("step")["lambda"].to_numpy(np.float64)[: self.steps]
                for name, rows in at.groupby("method", sort=False)
                if len(rows) >= self.steps
            }
            self._lambda_cache[level] = (str(at["fold"].iloc[0]), by_method)
        return self._lambda_cache[level]

    def _intersection(self, obs: Observed) -> str:
        """The pedestrian's intersection: given (any name: one the run knows has its position
        checked, a new one is served as new), or inferred from its last position."""
        p0 = obs.p0
        if obs.intersection is not None:
            if obs.intersection not in self.intersections:
                logger.warning(
                    "pedestrian %s: intersection %r is new to this run (it knows %s): methods "
                    "needing its history fall back",
                    obs.pedestrian,
                    obs.intersection,
                    ", ".join(self.intersections) or "none",
                )
                return obs.intersection
            box = self.extents.get(obs.intersection)
            if box is not None and _distance_to_box(p0, box) > FAR_OUTSIDE_M:
                raise PredictInputError(
                    f"pedestrian {obs.pedestrian}: last position ({p0[0]:.1f}, {p0[1]:.1f}) is "
                    f"{_distance_to_box(p0, box):.0f} m outside intersection {obs.intersection} "
                    f"(its data span x {box[0]:.0f}…{box[2]:.0f}, y {box[1]:.0f}…{box[3]:.0f} m): "
                    "check the coordinates' frame"
                )
            return obs.intersection
        if not self.extents:
            raise PredictInputError(
                "this model has no history: name the intersection (any name is served)"
            )
        gaps = {name: _distance_to_box(p0, box) for name, box in self.extents.items()}
        nearest = min(gaps, key=gaps.get)
        if gaps[nearest] > FAR_OUTSIDE_M:
            raise PredictInputError(
                f"pedestrian {obs.pedestrian}: last position ({p0[0]:.1f}, {p0[1]:.1f}) is far "
                f"outside every intersection (nearest: {nearest}, {gaps[nearest]:.0f} m away); "
                "check the coordinates' frame or name the intersection (a new one is served)"
            )
        inside = [name for name, gap in gaps.items() if gap == 0.0]
        if len(inside) > 1:
            raise PredictInputError(
                f"pedestrian {obs.pedestrian}: its position lies within intersections "
                f"{', '.join(sorted(inside))} (they share coordinates): name the intersection"
            )
        return nearest

    def _infos(
        self, batch: Sequence[Observed], where: Sequence[str], labelled: bool
    ) -> list[InstanceInfo]:
        """The batch as the engine's instances; oracle labels only when ``labelled`` (the one
        method that reads them is asked for)."""
        past = np.stack([o.past for o in batch])
        labels = np.full(len(batch), UNAVAILABLE, dtype=object)
        padding = np.zeros(past.shape[:2], dtype=bool)
        for name in (set(where) & set(self.region_shapes)) if labelled else ():
            at = np.flatnonzero(np.asarray(where) == name)
            labels[at] = label_chunk_values(past[at], padding[at], self.region_shapes[name])
        columns = live_context(
            past,
            np.asarray(where, dtype=object),
            np.array([o.signal_state for o in batch], dtype=object),
            np.array([o.signal_age_s for o in batch], dtype=float),
            maps=self.context_maps,
            settings=self.context_settings,
            dt=self.context.options.dt,
        )
        contexts = [dict(zip(columns, values, strict=True)) for values in zip(*columns.values())]
        return [
            InstanceInfo(
                index=i,
                instance_id=f"query/{i}",
                chunk_id=f"query/{i}",
                intersection=where[i],
                track_id=o.pedestrian,
                fold=0,
                p0=o.p0,
                v0=o.v0,
                past=o.past,
                label=str(labels[i]),
                heading=float(heading(o.past)),
                context={k: v.item() if hasattr(v, "item") else v for k, v in contexts[i].items()},
            )
            for i, o in enumerate(batch)
        ]

    def _with_queries(self, infos: Sequence[InstanceInfo], names: Iterable[str]) -> FoldContext:
        """The context with the batch's transformer queries: the encoder's embeddings of the
        observed chunks (``embed_raw_chunks``, as the embed stage), by their chunk ids, in the
        transformer space of ``transformer_clusters`` and of ``context_clusters`` (``space:
        transformer``), where asked."""
        state = self.context.state
        spaces = {
            name: state[name]
            for name in (TRANSFORMER, CONTEXT)
            if name in names and name in state and _transformer_space(state[name]) is not None
        }
        if not spaces:
            return self.context
        ids = pd.Index([info.chunk_id for info in infos])
        if self.encoder is None or self.normaliser is None:
            vectors = VectorTable(ids[:0], np.zeros((0, 0)))
        else:
            values = np.stack([info.past for info in infos])
            vectors = VectorTable(
                ids,
                embed_raw_chunks(
                    self.encoder,
                    self.normaliser,
                    values,
                    np.zeros(values.shape[:2], dtype=bool),
                    batch_size=self.embed_batch_size,
                    # the caller's torch threads: resizing the pool on every request costs more
                    # than one chunk's forward pass
                    num_threads=torch.get_num_threads(),
                ).astype(np.float64),
            )
        queried = dict(state)
        for name, method in spaces.items():
            cluster = method.cluster if isinstance(method, ContextState) else method
            cluster = replace(cluster, space=replace(cluster.space, vectors=vectors))
            queried[name] = (
                replace(method, cluster=cluster) if isinstance(method, ContextState) else cluster
            )
        return replace(self.context, state=queried)

    def _assignment(
        self, name: str, info: InstanceInfo, ctx: FoldContext
    ) -> tuple[tuple[int, ...], float | None]:
        """The cluster(s) a cluster method chose and the query's distance (reported)."""
        if name not in SPACE_OF or name not in ctx.state:
            return (), None
        state: MethodState = ctx.state[name]
        space = state.space
        if space.reason is not None or space.index is None:
            return (), None
        vector = space.query(info)
        if vector is None:
            return (), None
        distance = float(space.index.assign(np.asarray(vector, np.float64)[None, :]).distance[0])
        clusters = nearest_clusters(space, vector, state.settings.n_clusters)
        return tuple(int(c) for c in clusters), distance if math.isfinite(distance) else None


@dataclass(frozen=True)
class Calibration:
    """How a request's sets are calibrated: the level and the λ table's fold (None: raw sets)
    and the answer's ``calibration`` label."""

    level: float | None
    fold: str | None
    label: str


def _level_value(level: Any) -> float:
    """A level in (0, 1) from a number or its text (the HTTP column may hold either)."""
    try:
        value = float(level)
    except (TypeError, ValueError):
        value = math.nan
    if isinstance(level, bool) or not 0 < value < 1:
        raise PredictInputError(
            f'level={level!r} must be a number in (0, 1), e.g. 0.99, or "none" for raw sets'
        )
    return value


def _transformer_space(method: Any) -> MethodState | None:
    """The transformer-space cluster state of a prepared method (``transformer_clusters``, or
    ``context_clusters`` with ``space: transformer``) that can answer queries, else None."""
    cluster = method.cluster if isinstance(method, ContextState) else method
    if not isinstance(cluster, MethodState) or cluster.space.reason is not None:
        return None
    return cluster if cluster.space.space == "transformer" else None


def _distance_to_box(point: np.ndarray, box: np.ndarray) -> float:
    below = np.maximum(box[:2] - point, 0.0)
    above = np.maximum(point - box[2:], 0.0)
    return float(np.hypot(*np.maximum(below, above)))


def _extents(bank: HistoryBank, regions: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """(xmin, ymin, xmax, ymax) of each intersection's history chunks and regions."""
    boxes: dict[str, list[np.ndarray]] = {}
    for name in np.unique(bank.intersection) if len(bank) else []:
        b = bank.bounds[bank.intersection == name]
        boxes.setdefault(str(name), []).append(
            np.array([b[:, 0].min(), b[:, 1].min(), b[:, 2].max(), b[:, 3].max()])
        )
    for name, collection in regions.items():
        geometries = [shape(f["geometry"]) for f in collection.get("features") or []]
        if geometries:
            b = shapely.bounds(geometries)
            boxes.setdefault(name, []).append(
                np.array([b[:, 0].min(), b[:, 1].min(), b[:, 2].max(), b[:, 3].max()])
            )
    return {
        name: np.r_[np.min([p[:2] for p in parts], 0), np.max([p[2:] for p in parts], 0)]
        for name, parts in boxes.items()
    }
