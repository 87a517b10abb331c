"""``python -m kedro <args>`` as a process forked from a server that has imported what a Kedro run
of this project imports (Kedro, MLflow, torch, the project's hooks and pipelines): each run is a
real process of its own (its pid, working directory, environment, stdout and stderr, signals,
exit code) without the seconds a new interpreter spends importing them (docs/testing.md).

The server reads one JSON request a line from its request pipe and answers one JSON line:
``{"start": {"args", "cwd", "env", "stdout", "stderr"}}`` forks a run and answers its ``pid``;
``{"poll": pid}`` answers its ``returncode`` (``null`` while it runs; negative: the signal that
ended it, as ``subprocess.Popen`` says), reaping it once it ended. Each ended run leaves a line
with its exit code and CPU seconds in the server's log (``server.log`` in its temp folder).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# What ``kedro run`` imports in this project before a node runs (the CLI and its plugins' commands,
# the settings with the hooks, the pipelines, MLflow's SQL store); the runs import the rest.
PRELOAD = (
    "kedro.framework.cli.cli",
    "kedro.framework.session",
    "ped_pipeline.settings",
    "ped_pipeline.pipeline_registry",
    "mlflow.store.tracking.sqlalchemy_store",
)
POLL_S = 0.05
# Read when the server starts (the import path, the thread pools torch and BLAS create on import):
# a run that sets them otherwise needs an interpreter of its own (subprocess).
IMPORT_TIME_VARIABLES = ("PYTHONPATH", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def _run_in_child(request: dict) -> None:
    """In the forked process: become ``python -m kedro <args>`` in ``cwd`` with ``env``."""
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    written = os.O_WRONLY | os.O_CREAT | os.O_TRUNC
    for fd, path, mode in ((0, os.devnull, os.O_RDONLY), (1, request["stdout"], written)):
        opened = os.open(path, mode, 0o644)
        os.dup2(opened, fd)
        os.close(opened)
    if request["stderr"] == request["stdout"]:  # as stderr=subprocess.STDOUT
        os.dup2(1, 2)
    else:
        opened = os.open(request["stderr"], written, 0o644)
        os.dup2(opened, 2)
        os.close(opened)
    sys.argv = ["python -m kedro", *request["args"]]
    # Kedro reads the project's conf/logging.yml from the working directory when it is imported
    # (the server was not in the project): read it here, as a new process would.
    from kedro.framework.project import LOGGING

    LOGGING.__init__()
    from kedro.framework.cli import main

    main()  # ends with SystemExit: the interpreter exits as a new process would


def serve(requests: int, answers: int) -> None:
    for module in PRELOAD:
        __import__(module)
    from kedro.framework.cli.utils import load_entry_points

    from ped_pipeline.pipeline_registry import register_pipelines

    for group in ("global", "project"):
        load_entry_points(group)
    register_pipelines()  # imports every pipeline's nodes
    reader = os.fdopen(requests, "r")
    writer = os.fdopen(answers, "w")
    for line in reader:
        request = json.loads(line)
        if "start" in request:
            sys.stdout.flush()
            sys.stderr.flush()
            pid = os.fork()
            if pid == 0:
                _run_in_child(request["start"])
                raise SystemExit(0)  # main() always exits; never back into this loop
            answer = {"pid": pid}
        else:
            pid, status, usage = os.wait4(request["poll"], os.WNOHANG)
            answer = {"returncode": os.waitstatus_to_exitcode(status) if pid else None}
            if pid:  # the server's log: what each run cost (docs/testing.md's timings)
                cpu = usage.ru_utime + usage.ru_stime
                sys.stdout.write(f"run {pid}: exit {answer['returncode']}, {cpu:.2f} s CPU\n")
                sys.stdout.flush()
        writer.write(json.dumps(answer) + "\n")
        writer.flush()


class KedroServer:
    """The server process of this worker (started on first use, ended with the worker)."""

    def __init__(self) -> None:
        self._process: subprocess.Popen | None = None

    def _ask(self, request: dict) -> dict:
        if self._process is None or self._process.poll() is not None:
            self._start()
        os.write(self._requests, (json.dumps(request) + "\n").encode())
        line = self._answers.readline()
        if not line:
            raise RuntimeError(f"the kedro server stopped: see {self._log}")
        return json.loads(line)

    def _start(self) -> None:
        self._environment = {name: os.environ.get(name) for name in IMPORT_TIME_VARIABLES}
        requests_read, self._requests = os.pipe()
        answers_read, answers_write = os.pipe()
        folder = Path(tempfile.mkdtemp(prefix="kedro_server_"))  # no conf/ here: no info.log
        self._log = folder / "server.log"
        self._process = subprocess.Popen(
            [sys.executable, __file__, str(requests_read), str(answers_write)],
            cwd=folder,
            stdin=subprocess.DEVNULL,
            stdout=self._log.open("w"),
            stderr=subprocess.STDOUT,
            pass_fds=(requests_read, answers_write),
        )
        os.close(requests_read)
        os.close(answers_write)
        self._answers = os.fdopen(answers_read, "r")

    def start(self, args, cwd: Path, env: dict, stdout: Path, stderr: Path) -> ForkedRun:
        """``python -m kedro <args>`` started in ``cwd`` with ``env``, its output in ``stdout``
        and ``stderr`` (the same path: one file, as ``stderr=subprocess.STDOUT``)."""
        if self._process is None or self._process.poll() is not None:
            self._start()
        differ = [n for n in IMPORT_TIME_VARIABLES if env.get(n) != self._environment[n]]
        if differ:
            raise ValueError(
                f"kedro {' '.join(args)}: {', '.join(differ)} differ from the kedro server's "
                "(they act when Python starts): run it as a subprocess of its own"
            )
        for path in (stdout, stderr):  # there when this returns, as with Popen's open files
            Path(path).write_text("")
        request = {
            "args": list(args),
            "cwd": str(cwd),
            "env": dict(env),
            "stdout": str(stdout),
            "stderr": str(stderr),
        }
        return ForkedRun(self, self._ask({"start": request})["pid"], list(args))

    def run(self, args, cwd: Path, env: dict) -> subprocess.CompletedProcess:
        """``subprocess.run(..., capture_output=True, text=True)`` of ``python -m kedro <args>``."""
        with tempfile.TemporaryDirectory(prefix="kedro_run_") as folder:
            out, err = Path(folder) / "stdout", Path(folder) / "stderr"
            code = self.start(args, cwd, env, out, err).wait()
            return subprocess.CompletedProcess(
                ["kedro", *args], code, out.read_text(), err.read_text()
            )


class ForkedRun:
    """What the tests use of ``subprocess.Popen`` for a forked run."""

    def __init__(self, server: KedroServer, pid: int, args: list[str]) -> None:
        self._server, self.pid, self.args, self.returncode = server, pid, args, None

    def poll(self) -> int | None:
        if self.returncode is None:
            self.returncode = self._server._ask({"poll": self.pid})["returncode"]
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(self.args, timeout)
            time.sleep(POLL_S)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


if __name__ == "__main__":
    serve(int(sys.argv[1]), int(sys.argv[2]))
