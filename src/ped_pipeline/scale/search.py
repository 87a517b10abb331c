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
from typing import Any

import numpy as np
import pandas as pd

from ped_pipeline.encoder import embed_raw_chunks, fit_encoder
from ped_pipeline.errors import UserError
from ped_pipeline.evaluation.calibration import calibrate, gauge_table
from ped_pipeline.evaluation.fold_encoder import EncoderTraining
from ped_pipeline.evaluation.method_table import ClusterProducts, method_table
from ped_pipeline.evaluation.settings import EvaluationSettings
from ped_pipeline.parallel.runtime import ray_session, require_ray
from ped_pipeline.selection.settings import METHOD_NAMES, PHYSICS, ReachabilityConfig

SECTIONS = ("train", "cluster", "reachability", "evaluation")
DISTRIBUTIONS = ("uniform", "loguniform", "choice", "randint")
ALGORITHMS = ("optuna", "hyperopt", "random")
SCHEDULERS = ("asha", "fifo")
OBJECTIVE = "objective"  # the metric every trial reports (minimised)
# Methods a trial can evaluate: all but the labeling oracle (the trials have no chunk labels).
OBJECTIVE_METHODS = (*(m for m in METHOD_NAMES if m != "labeling"), PHYSICS)
WHERE = "conf/base/parameters_tune.yml"


@dataclass(frozen=True)
class TuneSettings:
    """The ``tune:`` parameters (docs/scale.md); an unknown key is an error naming it."""

    space: dict[str, dict[str, Any]]
    num_samples: int = 8
    max_concurrent_trials: int = 2
    cpus_per_trial: float = 1.0
    gpus_per_trial: float = 0.0
    algorithm: str = "optuna"
    seed: int = 42
    scheduler: str = "asha"
    grace_period: int = 1
    reduction_factor: int = 2
    coverage: float = 0.9
    method: str = "raw_clusters"
    inner_folds: int = 3
    address: str | None = None
    num_cpus: int | None = None
    storage_path: str | None = None

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> TuneSettings:
        p = copy.deepcopy(dict(params))
        sections = {
            "search": {"algorithm", "seed"},
            "scheduler": {"name", "grace_period", "reduction_factor"},
            "objective": {"coverage", "method", "inner_folds"},
            "ray": {"address", "num_cpus", "storage_path"},
            "resources_per_trial": {"cpu", "gpu"},
        }
        known = {"space", "num_samples", "max_concurrent_trials", *sections}
        _refuse_unknown("tune", set(p), known)
        for name, keys in sections.items():
            _refuse_unknown(f"tune.{name}", set(p.get(name) or {}), keys)
        search, scheduler = p.get("search") or {}, p.get("scheduler") or {}
        objective, ray = p.get("objective") or {}, p.get("ray") or {}
        resources = p.get("resources_per_trial") or {}
        settings = cls(
            space=dict(p.get("space") or {}),
            num_samples=int(p.get("num_samples", cls.num_samples)),
            max_concurrent_trials=int(p.get("max_concurrent_trials", cls.max_concurrent_trials)),
            cpus_per_trial=float(resources.get("cpu", cls.cpus_per_trial)),
            gpus_per_trial=float(resources.get("gpu", cls.gpus_per_trial)),
            algorithm=str(search.get("algorithm", cls.algorithm)),
            seed=int(search.get("seed", cls.seed)),
            scheduler=str(scheduler.get("name", cls.scheduler)),
            grace_period=int(scheduler.get("grace_period", cls.grace_period)),
            reduction_factor=int(scheduler.get("reduction_factor", cls.reduction_factor)),
            coverage=float(objective.get("coverage", cls.coverage)),
            method=str(objective.get("method", cls.method)),
            inner_folds=int(objective.get("inner_folds", cls.inner_folds)),
            address=ray.get("address"),
            num_cpus=ray.get("num_cpus"),
            storage_path=ray.get("storage_path"),
        )
        for key, value, allowed in (
            ("search.algorithm", settings.algorithm, ALGORITHMS),
            ("scheduler.name", settings.scheduler, SCHEDULERS),
        ):
            if value not in allowed:
                raise UserError(f"{WHERE}: tune.{key} must be one of {allowed}, got {value!r}")
        if not settings.space:
            raise UserError(f"{WHERE}: tune.space is empty: give at least one key to search")
        if settings.method not in OBJECTIVE_METHODS:
            raise UserError(
                f"{WHERE}: tune.objective.method must be one of {OBJECTIVE_METHODS}, "
                f"got {settings.method!r}"
            )
        if not 0 < settings.coverage < 1:
            raise UserError(f"{WHERE}: tune.objective.coverage must lie in (0, 1)")
        return settings

    @property
    def objective(self) -> str:
        """``encoder_mse`` for a space of ``train.*`` keys only, else ``calibrated_area``."""
        return (
            "encoder_mse" if all(k.startswith("train.") for k in self.space) else "calibrated_area"
        )


def _refuse_unknown(where: str, keys: set, known: set) -> None:
    unknown = sorted(keys - known)
    if unknown:
        raise UserError(f"{WHERE}: unknown {where} key(s) {unknown}; known: {sorted(known)}")


# ---------------------------------------------------------------------------------- the space
def check_space(space: Mapping[str, Mapping[str, Any]], base: Mapping[str, Any]) -> None:
    """Every key of the space names an existing parameter of ``base`` (``{section: params}``)
    and one distribution with valid arguments; a UserError naming the key otherwise."""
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
    pool = track_split[track_split["split"].isin(["train", "validation"])].reset_index(drop=True)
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


def calibrated_area(params: Mapping[str, Any], data: SearchData, settings: TuneSettings) -> float:
    """Mean calibrated area (m²) of ``settings.method`` at coverage ``settings.coverage`` and the
    final step, cross-conformal over an inner CV by track of the train + validation tracks."""
    from ped_pipeline.selection.engine import run_methods  # the engine with its pool

    reach = dict(params["reachability"])
    reach.update(
        methods=[settings.method],
        cv_folds=settings.inner_folds,
        intersections=None,
        n_jobs=1,
        backend="process",
        progress=False,
    )
    config = ReachabilityConfig.from_params(reach)
    evaluation = EvaluationSettings.from_params(params["evaluation"])
    embeddings = None
    if settings.method == "transformer_clusters" and not evaluation.retrain_encoder:
        embeddings = _embeddings(params["train"], data)  # else one encoder per inner fold
    products = ClusterProducts(
        embeddings, None, None, None, params["cluster"], params["train"], evaluation
    )
    rows = run_methods(
        data.instances,
        data.chunks,
        data.track_split,
        None,
        settings=config.selection,
        options=config.options,
        methods=method_table(
            config.selection, data.instances, data.chunks, data.track_split, products
        ),
    )
    _, calibrated = calibrate(gauge_table(rows), [settings.coverage])
    final = calibrated[calibrated["step"] == calibrated["step"].max()]
    return float(final["calibrated_area"].mean())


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
