"""MLflow runs that compare: a name that says what ran, the complete parameter set, tags of the
pipelines, and experiments of the model-training kind; and the store look-ups the other hooks share
(runs across experiments, lines of a run's description).

kedro-mlflow names a run after its pipeline (every full run is ``__default__``) and logs only the
parameters of the nodes that ran, so a partial run lacks the others and MLflow's compare view shows
them as differences. These hooks run around kedro-mlflow's ``before_pipeline_run`` (which starts the
run): :class:`MlflowRunNameHook` before it, :class:`MlflowRunRecordHook` after it.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import mlflow
from kedro.framework.hooks import hook_impl
from mlflow.entities import Param
from mlflow.tracking import MlflowClient
from mlflow.utils.mlflow_tags import MLFLOW_RUN_NOTE
from mlflow.utils.validation import MAX_PARAM_VAL_LENGTH, MAX_PARAMS_TAGS_PER_BATCH

# The UI opens an experiment by this tag: "custom_model_development" is MLflow's "Model training"
# view (runs, metrics, compare); without the tag MLflow 3 shows its GenAI view (traces).
EXPERIMENT_KIND_TAG = "mlflow.experimentKind"
MODEL_TRAINING = "custom_model_development"
PIPELINES_TAG = "ped_pipeline.pipelines"
ENV_TAG = "ped_pipeline.env"
OVERRIDES_TAG = "ped_pipeline.overrides"
SEPARATOR = " · "
MAX_RUN_NAME = 200
# The node selections of ``kedro run`` (``--tags``, ``--nodes``, …), as ``run_params`` names them.
SELECTORS = "tags node_names from_nodes to_nodes from_inputs to_outputs namespaces".split()


def flatten(params: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested parameters → ``{"a.b.c": value}`` (kedro-mlflow's recursive ``"."`` flattening)."""
    flat: dict[str, Any] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def environment(context) -> str:
    """The configuration environment a session runs in (``kedro run`` without ``--env``: the
    loader's default run environment)."""
    loader = context.config_loader
    return context.env or getattr(loader, "default_run_env", None) or "base"


def pipeline_names(run_params: Mapping[str, Any]) -> list[str]:
    """The pipelines a ``kedro run`` ran (``__default__`` when none was named)."""
    names = run_params.get("pipeline_names") or run_params.get("pipeline_name") or ["__default__"]
    return [names] if isinstance(names, str) else list(names)


def run_name(
    env: str,
    pipelines: Sequence[str],
    overrides: Mapping[str, Any],
    selectors: Mapping[str, Iterable[str]] | None = None,
) -> str:
    """``env · pipelines · key=value …``: what ran, as the MLflow run name, e.g.
    ``sind · __default__ · evaluation.cv_folds=10``. Node selections (``--tags``, ``--nodes``…)
    appear as ``tags=a,b``; the name is cut at :data:`MAX_RUN_NAME` characters."""
    parts = [env, "+".join(pipelines)]
    parts += [f"{k}={','.join(v)}" for k, v in (selectors or {}).items() if v]
    parts += [f"{k}={v}" for k, v in flatten(overrides).items()]
    name = SEPARATOR.join(parts)
    return name if len(name) <= MAX_RUN_NAME else name[: MAX_RUN_NAME - 1] + "…"


def mlflow_params(params: Mapping[str, Any]) -> dict[str, str]:
    """The parameters as MLflow stores them: flattened keys, ``str`` values cut at MLflow's limit
    (as kedro-mlflow's ``long_params_strategy: truncate`` does, so both log the same values)."""
    return {
        re.sub(r"[^/\w.\- :]", "_", key): str(value)[:MAX_PARAM_VAL_LENGTH]
        for key, value in flatten(params).items()
    }


def search_all_runs(client: MlflowClient, filter_string: str, **kwargs: Any) -> list:
    """The runs of every experiment of the store that match ``filter_string``."""
    experiments = [e.experiment_id for e in client.search_experiments()]
    return list(client.search_runs(experiments, filter_string, **kwargs)) if experiments else []


def append_note(client: MlflowClient, run_id: str, line: str) -> None:
    """Adds ``line`` (Markdown) as a paragraph of the run's description (``mlflow.note.content``,
    the tag the UI shows)."""
    note = client.get_run(run_id).data.tags.get(MLFLOW_RUN_NOTE, "")
    client.set_tag(run_id, MLFLOW_RUN_NOTE, f"{note}\n\n{line}" if note else line)


class ContextHook:
    """A hook that reads the session's context in its later hooks."""

    _context = None

    @hook_impl
    def after_context_created(self, context) -> None:
        self._context = context


class MlflowRunNameHook(ContextHook):
    """Names the run before kedro-mlflow starts it (unless ``mlflow.yml`` gives a name)."""

    @hook_impl(tryfirst=True)
    def before_pipeline_run(self, run_params: dict[str, Any], pipeline, catalog) -> None:
        config = getattr(self._context, "mlflow", None)
        if config is None or config.tracking.run.name:
            return
        config.tracking.run.name = run_name(
            environment(self._context),
            pipeline_names(run_params),
            run_params.get("runtime_params") or {},
            {k: run_params.get(k) or () for k in SELECTORS},
        )


class MlflowRunRecordHook(ContextHook):
    """Once the run is started: every resolved parameter, the pipelines, environment and overrides
    as tags, and the experiment marked as a model-training experiment."""

    @hook_impl(trylast=True)
    def before_pipeline_run(self, run_params: dict[str, Any], pipeline, catalog) -> None:
        run = mlflow.active_run()
        if run is None or self._context is None:  # tracking disabled for this pipeline
            return
        client = MlflowClient()
        experiment = client.get_experiment(run.info.experiment_id)
        if experiment.tags.get(EXPERIMENT_KIND_TAG) is None:
            client.set_experiment_tag(experiment.experiment_id, EXPERIMENT_KIND_TAG, MODEL_TRAINING)
        params = [Param(k, v) for k, v in mlflow_params(self._context.params).items()]
        for start in range(0, len(params), MAX_PARAMS_TAGS_PER_BATCH):
            client.log_batch(
                run.info.run_id, params=params[start : start + MAX_PARAMS_TAGS_PER_BATCH]
            )
        overrides = flatten(run_params.get("runtime_params") or {})
        client.set_tag(run.info.run_id, PIPELINES_TAG, ",".join(pipeline_names(run_params)))
        client.set_tag(run.info.run_id, ENV_TAG, environment(self._context))
        client.set_tag(
            run.info.run_id, OVERRIDES_TAG, ",".join(f"{k}={v}" for k, v in overrides.items())
        )
