"""An MLflow run's status says how the run ended.

Left alone, Ctrl-C ends a run as FINISHED (MLflow's exit handler closes the active run), SIGTERM and
SIGKILL leave it RUNNING forever. :class:`RunStatusHook`

- records, once the run is open, the host, pid and process identity (boot id and start time: a
  reused pid is not mistaken for the run's process) as tags;
- on SIGINT or SIGTERM raises ``KeyboardInterrupt`` in the running node and, on the way out, marks
  the run KILLED with the reason (tag :data:`REASON_TAG` and a line of the run's description);
- on an error adds the reason to the FAILED run kedro-mlflow closes;
- at the next start, marks KILLED every RUNNING run of this host whose process is gone (SIGKILL,
  power loss), with a log line.
"""

from __future__ import annotations

import atexit
import logging
import os
import signal
import socket
from pathlib import Path
from typing import Any

import mlflow
from kedro.framework.hooks import hook_impl
from mlflow.entities import RunStatus
from mlflow.tracking import MlflowClient

from .mlflow_runs import append_note, search_all_runs

logger = logging.getLogger(__name__)

HOST_TAG = "ped_pipeline.host"
PID_TAG = "ped_pipeline.pid"
PROCESS_TAG = "ped_pipeline.process"  # boot id and start time of the pid: the process's identity
REASON_TAG = "ped_pipeline.end_reason"
SIGNALS = (signal.SIGINT, signal.SIGTERM)
KILLED = RunStatus.to_string(RunStatus.KILLED)


def process_identity(pid: int) -> str | None:
    """``<boot id>:<start time>`` of a live process, ``None`` when it does not exist.

    Linux: from /proc (the start time in clock ticks since boot, the boot id changes at reboot).
    Elsewhere only whether the pid exists (``"alive"``)."""
    stat = Path(f"/proc/{pid}/stat")
    boot = Path("/proc/sys/kernel/random/boot_id")
    if boot.is_file():
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            return None
        return f"{boot.read_text().strip()}:{fields[19]}"  # field 22 of stat: starttime
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        pass
    return "alive"


def is_gone(tags: dict[str, str]) -> bool:
    """Whether the process a run's tags name no longer runs (on this host)."""
    pid = tags.get(PID_TAG)
    if tags.get(HOST_TAG) != socket.gethostname() or not pid or not pid.isdigit():
        return False
    identity = process_identity(int(pid))
    return identity is None or identity != tags.get(PROCESS_TAG, identity)


def mark_dead_runs(client: MlflowClient) -> list[str]:
    """Marks KILLED each RUNNING run of this host whose process is gone; returns their ids."""
    running = search_all_runs(
        client, f"attributes.status = 'RUNNING' and tags.`{HOST_TAG}` = '{socket.gethostname()}'"
    )
    dead = [run for run in running if is_gone(run.data.tags)]
    for run in dead:
        reason = (
            f"process {run.data.tags[PID_TAG]} on {run.data.tags[HOST_TAG]} ended without closing"
            " the run (killed, or the machine stopped); found at the next start"
        )
        client.set_tag(run.info.run_id, REASON_TAG, reason)
        append_note(client, run.info.run_id, f"Ended: KILLED, {reason}.")
        client.set_terminated(run.info.run_id, KILLED)
        logger.warning(
            "MLflow run %s (%s) was left RUNNING: %s; marked KILLED",
            run.info.run_id,
            run.info.run_name,
            reason,
        )
    return [run.info.run_id for run in dead]


class RunInterrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived during a run."""


class RunStatusHook:
    """Host and pid tags at run start, KILLED with a reason on a signal, dead runs found at start."""

    def __init__(self) -> None:
        self._run_id: str | None = None
        self._node: str | None = None  # the node running, or the last one that ran
        self._in_node = False
        self._reason: str | None = None
        self._previous_handlers: dict[int, Any] = {}
        self._pid = os.getpid()
        self._exit_handler_registered = False

    @hook_impl
    def before_pipeline_run(self, run_params: dict[str, Any], pipeline, catalog) -> None:
        run = mlflow.active_run()  # kedro-mlflow opened it (its hook runs before this one)
        if run is None:
            return
        client = MlflowClient()
        mark_dead_runs(client)
        self._run_id = run.info.run_id
        self._reason, self._node, self._in_node = None, None, False
        self._pid = os.getpid()
        client.set_tag(self._run_id, HOST_TAG, socket.gethostname())
        client.set_tag(self._run_id, PID_TAG, str(self._pid))
        client.set_tag(self._run_id, PROCESS_TAG, process_identity(self._pid) or "")
        self._install_signal_handlers()
        if not self._exit_handler_registered:  # runs before MLflow's (LIFO), which says FINISHED
            atexit.register(self._close_interrupted_run)
            self._exit_handler_registered = True

    @hook_impl
    def before_node_run(self, node, catalog, inputs, is_async) -> None:
        self._node, self._in_node = node.name, True

    @hook_impl
    def after_node_run(self, node, catalog, inputs, outputs, is_async) -> None:
        self._in_node = False

    @hook_impl
    def after_pipeline_run(self, run_params, run_result, pipeline, catalog) -> None:
        self._restore_signal_handlers()
        self._run_id = None

    @hook_impl
    def on_pipeline_error(self, error: Exception, run_params, pipeline, catalog) -> None:
        self._restore_signal_handlers()
        if self._run_id is None:
            return
        message = " ".join(str(error).split())[:400]
        reason = f"{type(error).__name__}{self._where('in')}: {message}"
        client = MlflowClient()
        client.set_tag(self._run_id, REASON_TAG, reason)
        append_note(client, self._run_id, f"Ended: FAILED, {reason}")
        self._run_id = None

    def _where(self, preposition: str) -> str:
        """`` during node x`` while x runs, `` after node x`` between nodes."""
        if self._node is None:
            return ""
        return f" {preposition if self._in_node else 'after'} node {self._node}"

    def _install_signal_handlers(self) -> None:
        try:
            for signum in SIGNALS:
                self._previous_handlers[signum] = signal.signal(signum, self._interrupt)
        except ValueError:  # not the main thread (a session run from a worker): keep the defaults
            self._previous_handlers.clear()

    def _restore_signal_handlers(self) -> None:
        for signum, handler in self._previous_handlers.items():
            signal.signal(signum, handler)
        self._previous_handlers.clear()

    def _interrupt(self, signum: int, frame) -> None:
        if os.getpid() != self._pid:  # a forked worker process inherited the handler: the default
            if signum == signal.SIGINT:
                signal.default_int_handler(signum, frame)
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        self._reason = f"interrupted by {signal.Signals(signum).name}{self._where('during')}"
        self._restore_signal_handlers()  # a second Ctrl-C stops at once
        raise RunInterrupted(self._reason)

    def _close_interrupted_run(self) -> None:
        if self._reason is None or self._run_id is None:
            return
        client = MlflowClient()
        client.set_tag(self._run_id, REASON_TAG, self._reason)
        append_note(client, self._run_id, f"Ended: KILLED, {self._reason}.")
        # kedro-mlflow re-enters the run at every node: close each entry, or MLflow's exit handler
        # closes the next one as FINISHED.
        while mlflow.active_run() is not None:
            mlflow.end_run(KILLED)
        client.set_terminated(self._run_id, KILLED)
        logger.warning("MLflow run %s marked KILLED: %s", self._run_id, self._reason)
        self._run_id = None
