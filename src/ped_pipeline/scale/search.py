"""Hyperparameter search with Ray Tune (docs/scale.md): the search space of ``tune.space``, the two
objectives and the search itself, every trial an MLflow run logged from the driver.

* A space of ``train.*`` keys only: the encoder's validation masked MSE (the best epoch's), reported
  every epoch so ASHA can stop a poor trial early (``encoder.fit_encoder``, the train stage's fit).
* A space that touches ``cluster.*``, ``reachability.*`` or ``evaluation.*``: the mean calibrated
  area of ``tune.objective.method`` at coverage ``tune.objective.coverage`` (final step), from a
  cross-validation by track over the train + validation tracks (``selection.engine.run_methods``
  with ``cv_folds: tune.objective.inner_folds``, cross-conformal λ from
  ``evaluation.calibration``). Test tracks never reach a trial.

A trial calls the stages' own fit functions; no Kedro session runs inside it, and it never writes
to MLflow (Ray Tune's ``MLflowLoggerCallback`` logs each trial from the driver, nested under the
parent run with the ``mlflow.parentRunId`` tag).
"""

from __future__ import annotations

import copy
import logging
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any

import numpy as np
import pandas as pd
from pydantic import Field

from ped_pipeline.encoder import embed_raw_chunks, fit_encoder
from ped_pipeline.errors import UserError
from ped_pipeline.evaluation.fold_encoder import EncoderTraining
from ped_pipeline.evaluation.inner_cv import (
    calibrated_mean_areas,
    inner_cv_gauges,
    selection_tracks,
)
from ped_pipeline.evaluation.method_table import ClusterProducts
from ped_pipeline.evaluation.settings import EvaluationSettings
from ped_pipeline.parallel.runtime import ray_session, require_ray
from ped_pipeline.parameter_model import section
from ped_pipeline.selection.settings import METHOD_NAMES, PHYSICS, ReachabilityConfig

SECTIONS = ("train", "cluster", "reachability", "evaluation")
DISTRIBUTIONS = ("uniform", "loguniform", "choice", "randint")
ALGORITHMS = ("optuna", "hyperopt", "random")
SCHEDULERS = ("asha", "fifo")
OBJECTIVE = "objective"  # the metric every trial reports (minimised)
# Methods a trial can evaluate: all but the labeling oracle (the trials have no chunk labels).
OBJECTIVE_METHODS = (*(m for m in METHOD_NAMES if m != "labeling"), PHYSICS)
WHERE = "conf/base/parameters_tune.yml"


@section("tune.resources_per_trial", error=UserError)
class TrialResources:
    """``tune.resources_per_trial``."""

    cpu: Annotated[
        float,
        Field(description="Ray CPUs per trial (its torch threads when train.num_threads is null)"),
    ] = 1.0
    gpu: Annotated[
        float, Field(description="Ray GPUs per trial (train.device: auto then trains on it)")
    ] = 0.0


@section("tune.search", error=UserError)
class SearchSettings:
    """``tune.search``: the search library."""

    algorithm: Annotated[
        str, Field(description=f"{ALGORITHMS}: optuna (TPE), hyperopt (the paper's) or random")
    ] = "optuna"
    seed: Annotated[int, Field(description="the search's seed")] = 42

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise UserError(
                f"{WHERE}: tune.search.algorithm must be one of {ALGORITHMS}, "
                f"got {self.algorithm!r}"
            )


@section("tune.scheduler", error=UserError)
class SchedulerSettings:
    """``tune.scheduler``: which trials stop early."""

    name: Annotated[
        str,
        Field(description=f"{SCHEDULERS}: stop poor encoder trials early, or run every trial out"),
    ] = "asha"
    grace_period: Annotated[int, Field(description="epochs before ASHA may stop a trial")] = 1
    reduction_factor: Annotated[int, Field(description="ASHA's reduction factor")] = 2

    def __post_init__(self) -> None:
        if self.name not in SCHEDULERS:
            raise UserError(
                f"{WHERE}: tune.scheduler.name must be one of {SCHEDULERS}, got {self.name!r}"
            )


@section("tune.objective", error=UserError)
class ObjectiveSettings:
    """``tune.objective``: the calibrated-area objective (spaces beyond train.*)."""

    method: Annotated[str, Field(description=f"one of {OBJECTIVE_METHODS}")] = "raw_clusters"
    coverage: Annotated[
        float, Field(description="calibrated to this coverage (cross-conformal), final step")
    ] = 0.95
    inner_folds: Annotated[
        int, Field(description="CV folds by track over the train + validation tracks")
    ] = 3

    def __post_init__(self) -> None:
        if self.method not in OBJECTIVE_METHODS:
            raise UserError(
                f"{WHERE}: tune.objective.method must be one of {OBJECTIVE_METHODS}, "
                f"got {self.method!r}"
            )
        if not 0 < self.coverage < 1:
            raise UserError(f"{WHERE}: tune.objective.coverage must lie in (0, 1)")


@section("tune.ray", error=UserError)
class RaySettings:
    """``tune.ray``: where the trials run."""

    address: Annotated[
        str | None,
        Field(description='null: a local Ray (or RAY_ADDRESS); "host:6379" / "auto": a cluster'),
    ] = None
    num_cpus: Annotated[int | None, Field(description="local Ray's cores (null: all)")] = None
    storage_path: Annotated[
        str | None,
        Field(description="Ray Tune's trial folder (null: a temp folder, removed)"),
    ] = None


@section("tune", error=UserError)
class TuneSettings:
    """The ``tune:`` section (docs/scale.md)."""

    space: Annotated[
        dict[str, dict[str, Any]],
        Field(
            description="dotted parameter key: {uniform | loguniform | randint: [low, high]} or "
            "{choice: [...]} (checked by check_space)"
        ),
    ] = field(default_factory=dict)
    num_samples: Annotated[int, Field(description="trials")] = 8
    max_concurrent_trials: Annotated[int, Field(description="trials at once")] = 2
    resources_per_trial: TrialResources = field(default_factory=TrialResources)
    search: SearchSettings = field(default_factory=SearchSettings)
    # ``scheduler`` and ``objective`` name the groups in the YAML; as attributes they are the
    # scheduler's name and the objective the space decides (the properties below).
    scheduler_group: Annotated[SchedulerSettings, Field(alias="scheduler")] = field(
        default_factory=SchedulerSettings
    )
    objective_group: Annotated[ObjectiveSettings, Field(alias="objective")] = field(
        default_factory=ObjectiveSettings
    )
    ray: RaySettings = field(default_factory=RaySettings)

    @property
    def objective(self) -> str:
        """``encoder_mse`` for a space of ``train.*`` keys only, else ``calibrated_area``."""
        return (
            "encoder_mse" if all(k.startswith("train.") for k in self.space) else "calibrated_area"
        )

    @property
    def scheduler(self) -> str:
        return self.scheduler_group.name

    # The groups' keys by their former flat names.
    @property
    def cpus_per_trial(self) -> float:
        return self.resources_per_trial.cpu

    @property
    def gpus_per_trial(self) -> float:
        return self.resources_per_trial.gpu

    @property
    def algorithm(self) -> str:
        return self.search.algorithm

    @property
    def seed(self) -> int:
        return self.search.seed

    @property
    def grace_period(self) -> int:
        return self.scheduler_group.grace_period

    @property
    def reduction_factor(self) -> int:
        return self.scheduler_group.reduction_factor

    @property
    def method(self) -> str:
        return self.objective_group.method

    @property
    def coverage(self) -> float:
        return self.objective_group.coverage

    @property
    def inner_folds(self) -> int:
        return self.objective_group.inner_folds

    @property
    def address(self) -> str | None:
        return self.ray.address

    @property
    def num_cpus(self) -> int | None:
        return self.ray.num_cpus

    @property
    def storage_path(self) -> str | None:
        return self.ray.storage_path


# ---------------------------------------------------------------------------------- the space
def check_space(space: Mapping[str, Mapping[str, Any]], base: Mapping[str, Any]) -> None:
    """Every key of the space names an existing parameter of ``base`` (``{section: params}``)
    and one distribution with valid arguments; a UserError naming the key otherwise."""
    if not space:
        raise UserError(f"{WHERE}: tune.space is empty: give at least one key to search")
    for key, spec in space.items():
        section, *path = key.split(".")
        node: Any = base.get(section) if section in SECTIONS else None
        for part in path:
            node = node[part] if isinstance(node, Mapping) and part in node else KeyError
        if section not in SECTIONS or not path or node is KeyError:
            raise UserError(
                f"{WHERE}: tune.space key {key!r} is not a parameter of {'/'.join(SECTIONS)} "
                "in conf/base: name an existing key, e.g. train.learning_rate"
            )
        if not isinstance(spec, Mapping) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
            raise UserError(
                f"{WHERE}: tune.space.{key} must be one of {{{' | '.join(DISTRIBUTIONS)}: ...}}, "
                f"got {spec!r}"
            )
        ((kind, args),) = spec.items()
        bounded = kind != "choice"
        if bounded and not (
            isinstance(args, list | tuple) and len(args) == 2 and args[0] < args[1]
        ):
            raise UserError(f"{WHERE}: tune.space.{key}.{kind} needs [low, high] with low < high")
        if kind == "loguniform" and args[0] <= 0:
            raise UserError(f"{WHERE}: tune.space.{key}.loguniform needs low > 0")
        if not bounded and not (isinstance(args, list | tuple) and len(args) > 0):
            raise UserError(f"{WHERE}: tune.space.{key}.choice needs a non-empty list")


def ray_space(space: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Ray Tune's domains of the space (``randint``: low ≤ value ≤ high, both included)."""
    tune = require_ray("--pipelines=tune", "ray.tune")
    domains = {}
    for key, spec in space.items():
        ((kind, args),) = spec.items()
        domains[key] = {
            "uniform": lambda a: tune.uniform(float(a[0]), float(a[1])),
            "loguniform": lambda a: tune.loguniform(float(a[0]), float(a[1])),
            "randint": lambda a: tune.randint(int(a[0]), int(a[1]) + 1),
            "choice": lambda a: tune.choice(list(a)),
        }[kind](args)
    return domains


def in_space(space: Mapping[str, Mapping[str, Any]], values: Mapping[str, Any]) -> bool:
    """Whether every value lies in its key's distribution (the best-params check)."""
    for key, spec in space.items():
        ((kind, args),) = spec.items()
        value = values[key]
        if kind == "choice" and value not in args:
            return False
        if kind != "choice" and not args[0] <= value <= args[1]:
            return False
    return True


def with_values(base: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of ``{section: params}`` with each dotted key of ``values`` set."""
    out = copy.deepcopy(dict(base))
    for key, value in values.items():
        *parents, leaf = key.split(".")
        node = out
        for part in parents:
            node = node[part]
        node[leaf] = value.item() if isinstance(value, np.generic) else value
    return out


def nested(values: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted keys as nested dicts (what ``kedro run --config`` reads under ``run.params``)."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        *parents, leaf = key.split(".")
        node = out
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value.item() if isinstance(value, np.generic) else value
    return out


# ---------------------------------------------------------------------------------- objectives
@dataclass(frozen=True)
class SearchData:
    """What a trial reads: the chunks as arrays with their split (test tracks already left out),
    and for the calibrated-area objective the chunk and instance tables of those tracks."""

    training: EncoderTraining
    chunks: pd.DataFrame | None = None
    track_split: pd.DataFrame | None = None
    instances: pd.DataFrame | None = None


def search_data(
    chunks: pd.DataFrame,
    track_split: pd.DataFrame,
    instances: pd.DataFrame | None,
    train_params: Mapping[str, Any],
    objective: str,
) -> SearchData:
    """The trials' data: the train and validation tracks only (never the test tracks)."""
    pool = selection_tracks(track_split)
    kept = chunks[chunks["track_id"].isin(pool["track_id"])]
    training = EncoderTraining.from_tables(kept, pool, train_params)
    if objective == "encoder_mse":
        return SearchData(training)
    assert instances is not None, "the calibrated-area objective needs the instances"
    evaluated = instances[instances["track_id"].isin(pool["track_id"])].reset_index(drop=True)
    return SearchData(training, kept, pool, evaluated)


def encoder_mse(
    train_params: Mapping[str, Any],
    data: SearchData,
    report: Callable[[dict], None] | None = None,
) -> float:
    """The best epoch's validation masked MSE of an encoder fitted with ``train_params``;
    ``report`` receives each epoch's losses and the best objective so far."""
    t = data.training
    train, validation = t.split == "train", t.split == "validation"
    best = [math.inf]

    def on_epoch(entry: dict) -> None:
        best[0] = min(best[0], entry["validation_loss"])
        if report is not None:
            report(
                {
                    OBJECTIVE: best[0],
                    "validation_loss": entry["validation_loss"],
                    "train_loss": entry["train_loss"],
                }
            )

    fitted = fit_encoder(
        t.values[train],
        t.padding[train],
        t.values[validation],
        t.padding[validation],
        {**dict(train_params), "progress": False},
        on_epoch=on_epoch,
    )
    return float(fitted.result.best_validation_loss)


def calibrated_area(
    params: Mapping[str, Any], data: SearchData, settings: TuneSettings, *, n_jobs: int = 1
) -> float:
    """Mean calibrated area (m²) of ``settings.method`` at coverage ``settings.coverage`` and the
    final step, cross-conformal over an inner CV by track of the train + validation tracks
    (``evaluation.inner_cv``, the measure of the predictor's default method too); ``n_jobs``:
    the engine's process pool over the instances."""
    evaluation = EvaluationSettings.from_params(params["evaluation"])
    embeddings = None
    if settings.method == "transformer_clusters" and not evaluation.retrain_encoder:
        embeddings = _embeddings(params["train"], data)  # else one encoder per inner fold
    products = ClusterProducts(
        embeddings, None, None, None, params["cluster"], params["train"], evaluation
    )
    gauges = inner_cv_gauges(
        data.instances,
        data.chunks,
        data.track_split,
        None,
        settings=ReachabilityConfig.from_params(params["reachability"]),
        products=products,
        methods=[settings.method],
        inner_folds=settings.inner_folds,
        n_jobs=n_jobs,
    )
    areas = calibrated_mean_areas(gauges, [settings.coverage])
    return float(areas["mean_area"].iloc[0])


def _embeddings(train_params: Mapping[str, Any], data: SearchData) -> pd.DataFrame:
    """Embeddings of every chunk by one encoder fitted on the train tracks (validation for its
    best epoch): the encoder the inner CV's transformer space reuses across folds."""
    t = data.training
    train, validation = t.split == "train", t.split == "validation"
    fitted = fit_encoder(
        t.values[train],
        t.padding[train],
        t.values[validation],
        t.padding[validation],
        {**dict(train_params), "progress": False},
    )
    matrix = embed_raw_chunks(
        fitted.result.model, fitted.normaliser, t.values, t.padding, batch_size=t.embed_batch_size
    )
    table = pd.DataFrame(matrix, columns=[f"e{i}" for i in range(matrix.shape[1])])
    table.insert(0, "chunk_id", t.chunk_id)
    return table


# ---------------------------------------------------------------------------------- the search
def trial(config: dict, base: dict, data: SearchData, settings: TuneSettings) -> None:
    """One Ray Tune trial (runs on a Ray worker; its MLflow run is named ``trial_<id>``): the
    parameters with the trial's values, then the objective; every report goes to Ray Tune."""
    from ray import tune

    params = with_values(base, config)
    if params["train"].get("num_threads") is None:  # the trial's cores, not the machine's
        params["train"]["num_threads"] = max(1, int(settings.cpus_per_trial))
    if settings.objective == "encoder_mse":
        encoder_mse(params["train"], data, report=tune.report)
    else:
        tune.report({OBJECTIVE: calibrated_area(params, data, settings)})


@dataclass
class SearchOutcome:
    """The best trial's values and objective, and one row per trial."""

    best: dict[str, Any]
    best_objective: float
    trials: pd.DataFrame = field(default_factory=pd.DataFrame)


def run_search(
    settings: TuneSettings,
    base: Mapping[str, Any],
    data: SearchData,
    *,
    tracking_uri: str | None,
    experiment_name: str | None,
    parent_run_id: str | None,
) -> SearchOutcome:
    """The search: ``num_samples`` trials of ``settings.algorithm`` (at most
    ``max_concurrent_trials`` at once, ``cpus_per_trial`` each), ASHA for the encoder objective;
    each trial an MLflow run under ``parent_run_id`` (tracking_uri None: no MLflow). A failed
    trial is recorded (status ERROR, its MLflow run FAILED) and the search goes on."""
    check_space(settings.space, base)
    what = "--pipelines=tune"
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # the reporter that verbose=0 silences
    with ray_session(what, settings.address, settings.num_cpus):
        tune = require_ray(what, "ray.tune")
        callbacks = []
        if tracking_uri is not None:
            mlflow_integration = require_ray(what, "ray.air.integrations.mlflow")
            tags = {} if parent_run_id is None else {"mlflow.parentRunId": parent_run_id}
            callbacks.append(
                mlflow_integration.MLflowLoggerCallback(
                    tracking_uri=tracking_uri, experiment_name=experiment_name, tags=tags
                )
            )
        storage = settings.storage_path or tempfile.mkdtemp(prefix="ped_pipeline_tune_")
        try:
            tuner = tune.Tuner(
                tune.with_resources(
                    tune.with_parameters(trial, base=dict(base), data=data, settings=settings),
                    {"cpu": settings.cpus_per_trial, "gpu": settings.gpus_per_trial},
                ),
                param_space=ray_space(settings.space),
                tune_config=tune.TuneConfig(
                    metric=OBJECTIVE,
                    mode="min",
                    search_alg=_searcher(settings),
                    scheduler=_scheduler(settings, base),
                    num_samples=settings.num_samples,
                    max_concurrent_trials=None
                    if settings.algorithm == "random"
                    else settings.max_concurrent_trials,
                    reuse_actors=True,  # a worker keeps torch imported from trial to trial
                ),
                run_config=tune.RunConfig(
                    name="tune",
                    storage_path=storage,
                    callbacks=callbacks,
                    verbose=0,
                    failure_config=tune.FailureConfig(max_failures=0, fail_fast=False),
                ),
            )
            grid = tuner.fit()
        finally:
            if settings.storage_path is None:
                shutil.rmtree(storage, ignore_errors=True)
    return _outcome(grid, settings)


def _searcher(settings: TuneSettings) -> Any:
    what = "tune.search.algorithm"
    if settings.algorithm == "optuna":
        require_ray(what, "optuna")  # Ray's integration imports it only when used
        optuna = require_ray(what, "ray.tune.search.optuna")
        logging.getLogger("optuna").setLevel(logging.WARNING)  # after its import, which sets INFO
        return optuna.OptunaSearch(seed=settings.seed)
    if settings.algorithm == "hyperopt":
        require_ray(what, "hyperopt")
        hyperopt = require_ray(what, "ray.tune.search.hyperopt")
        return hyperopt.HyperOptSearch(random_state_seed=settings.seed)
    basic = require_ray(what, "ray.tune.search.basic_variant")
    return basic.BasicVariantGenerator(  # random sampling; it limits concurrency itself
        random_state=settings.seed, max_concurrent=settings.max_concurrent_trials
    )


def _scheduler(settings: TuneSettings, base: Mapping[str, Any]) -> Any:
    if settings.scheduler != "asha" or settings.objective != "encoder_mse":
        return None  # FIFO: the calibrated area is one report per trial
    schedulers = require_ray("tune.scheduler", "ray.tune.schedulers")
    return schedulers.ASHAScheduler(
        time_attr="training_iteration",
        max_t=int(base["train"]["max_epochs"]),
        grace_period=settings.grace_period,
        reduction_factor=settings.reduction_factor,
    )


def _last_line(error: BaseException) -> str:
    """The error's own message (a Ray task error's last line is the trial's exception)."""
    lines = [line for line in str(error).splitlines() if line.strip()]
    return lines[-1] if lines else type(error).__name__


def _outcome(grid: Any, settings: TuneSettings) -> SearchOutcome:
    rows = []
    for result in grid:
        metrics = result.metrics or {}
        rows.append(
            {
                "trial_id": metrics.get("trial_id", result.path.rsplit("_", 1)[-1]),
                "status": "ERROR" if result.error is not None else "TERMINATED",
                OBJECTIVE: metrics.get(OBJECTIVE, math.nan),
                "epochs": metrics.get("training_iteration", 0),
                "error": None if result.error is None else _last_line(result.error),
                **{k: result.config.get(k) for k in settings.space},
            }
        )
    trials = pd.DataFrame(rows).sort_values(OBJECTIVE, na_position="last", kind="stable")
    finished = trials[trials["status"] == "TERMINATED"].dropna(subset=[OBJECTIVE])
    if finished.empty:
        raise UserError(
            f"every one of the {len(trials)} tune trials failed (first error: "
            f"{trials['error'].dropna().iloc[0] if trials['error'].notna().any() else 'none'}): "
            f"check tune.space in {WHERE}"
        )
    best = finished.iloc[0]
    values = {
        k: best[k].item() if isinstance(best[k], np.generic) else best[k] for k in settings.space
    }
    return SearchOutcome(values, float(best[OBJECTIVE]), trials.reset_index(drop=True))
