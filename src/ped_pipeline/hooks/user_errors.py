"""A run that fails on the user's input or parameters ends with one line and a non-zero exit code.

Kedro re-raises whatever a run raised, and an uncaught exception prints a Rich traceback of
hundreds of lines. The core raises a plain :class:`~ped_pipeline.errors.UserError` (a
``ValueError``); :class:`UserErrorHook` turns it into a ``click.ClickException``, which Kedro's CLI
prints as one line ``Error: <message>`` with exit code 1:

- raised by the project's checks before a run (``after_context_created``, ``before_pipeline_run``:
  parameter keys, MLflow store, data root, inputs), by wrapping those hooks;
- raised during the run, by wrapping ``on_pipeline_error`` (after every other hook, kedro-mlflow's
  FAILED status included): the full traceback goes to the log file only (logger
  ``ped_pipeline.traceback``, ``conf/logging.yml``).

A user's problem is a ``UserError`` anywhere in the exception's chain, or a dataset that no node of
this run writes and that exists but cannot be read (a missing one stops the run before it starts:
:mod:`ped_pipeline.hooks.inputs`) (the deepest error an ``OSError`` or the dataset's own
``DatasetError``: a wrong ``raw_dir``, a model never trained). Any other error keeps its traceback:
it is a bug to report.
"""

from __future__ import annotations

import logging
from collections.abc import Generator, Iterator
from typing import Any

import click
from kedro.framework.hooks import hook_impl
from kedro.io import DatasetError

from ped_pipeline.errors import UserError
from ped_pipeline.hooks.inputs import producer

traceback_logger = logging.getLogger("ped_pipeline.traceback")


def exception_chain(error: BaseException) -> Iterator[BaseException]:
    """``error`` and its causes and contexts, outermost first (each once)."""
    seen: set[int] = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        yield error
        error = error.__cause__ or error.__context__


def innermost_message(error: BaseException) -> str:
    """The message of the deepest exception of the chain, on one line."""
    *_, deepest = exception_chain(error)
    return " ".join(str(deepest).split()) or type(deepest).__name__


def missing_input_message(dataset: str, error: BaseException) -> str:
    """One line for a dataset this run reads but cannot load, with what to do."""
    from kedro.framework.project import pipelines

    pipelines.set_requested(None)  # all of them, not only this run's (as Kedro does for its hints)
    writer = producer(dataset, {n: p for n, p in pipelines.items() if n != "__default__"})
    todo = (
        f"run the pipeline that writes it first (kedro run --pipelines={writer}) or check its path"
        if writer
        else "check its path (conf/<env>/catalog.yml, or the parameter that sets it, e.g. raw_dir)"
    )
    return f"cannot load {dataset}, an input of this run: {innermost_message(error)} — {todo}"


def one_line(error: UserError) -> click.ClickException:
    """What Kedro's CLI prints as ``Error: <message>`` (exit code 1) for ``error``."""
    return click.ClickException(error.message)


def _in_one_line() -> Generator[None, Any, Any]:
    """The body of a hook wrapper: the wrapped hooks' result, a UserError they raise in one line."""
    try:
        return (yield)
    except UserError as error:
        raise one_line(error) from error


class UserErrorHook:
    """Turns a refused or failed run caused by the user into one line; a failed run's traceback goes
    to the log file."""

    def __init__(self) -> None:
        self._inputs: set[str] = set()
        self._loading: str | None = None

    # The checks before a run (parameter keys, MLflow store, data root, inputs) raise in these two.
    @hook_impl(wrapper=True)
    def after_context_created(self, context):
        return (yield from _in_one_line())

    @hook_impl(wrapper=True)
    def before_pipeline_run(self, run_params: dict[str, Any], pipeline, catalog):
        self._inputs = set(pipeline.inputs())
        return (yield from _in_one_line())

    @hook_impl
    def before_dataset_loaded(self, dataset_name: str, node) -> None:
        self._loading = dataset_name

    @hook_impl
    def after_dataset_loaded(self, dataset_name: str, data: Any, node) -> None:
        self._loading = None

    def user_error(self, error: BaseException) -> UserError | None:
        """The UserError this failure amounts to, or ``None`` for a bug."""
        for link in exception_chain(error):
            if isinstance(link, UserError):
                return link
        *_, deepest = exception_chain(error)
        unreadable_input = (
            self._loading in self._inputs
            and isinstance(error, DatasetError)
            and isinstance(deepest, (OSError, DatasetError))  # missing or refused, not a bug
        )
        if unreadable_input:
            return UserError(missing_input_message(self._loading, error))
        return None

    @hook_impl(wrapper=True)
    def on_pipeline_error(self, error: Exception, run_params: dict[str, Any], pipeline, catalog):
        results = yield  # every other on_pipeline_error runs first (kedro-mlflow: run FAILED)
        user_error = self.user_error(error)
        if user_error is None:
            return results
        traceback_logger.error("%s", user_error.message, exc_info=error)
        raise one_line(user_error) from None  # the traceback is in the log file
