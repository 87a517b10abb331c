"""Run status on real signals, and what a run records of what it read, on one project history:

git checkout → demo + data_processing → train (finished) → train interrupted by SIGINT, by SIGTERM,
killed by SIGKILL (each while training: the node writes the encoder and its normalisation together
at its end, so the interrupted runs write neither) → embed.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import signal
import socket
import subprocess
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from hook_runs import (
    SMALL_DEMO,
    TINY_TRAIN,
    copy_project,
    kedro_in,
    runs,
    start_kedro,
    store_uri,
    wait_for,
)
from mlflow.tracking import MlflowClient

from ped_pipeline.hooks.mlflow_runs import PIPELINES_TAG
from ped_pipeline.hooks.run_status import (
    PID_TAG,
    REASON_TAG,
    RunStatusHook,
    is_gone,
    process_identity,
)

SIGNALS = ("SIGINT", "SIGTERM", "SIGKILL")
# Kedro's log line as the node function starts (it names the node without its namespace)
TRAINING_STARTS = "Running node: train_encoder_node: train_model("


def git(project: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(project), *args], capture_output=True, text=True, check=True
    ).stdout.strip()


def interrupted_training(project: Path, uri: str, signame: str) -> str:
    """Starts a long training, waits until it trains (its run RUNNING and the training node's
    function started), signals it."""
    client = MlflowClient(uri)
    known = {run.info.run_id for run in runs(client)}
    log = project / "info.log"
    started = log.read_text().count(TRAINING_STARTS)
    process = start_kedro(
        project, uri, "run", "--pipelines=train", f"--params={TINY_TRAIN},train.max_epochs=100000"
    )

    def training_run():
        return [
            run
            for run in runs(client, "attributes.status = 'RUNNING'")
            if run.info.run_id not in known
        ]

    try:
        [run] = wait_for(training_run, f"a training run to signal with {signame}")
        wait_for(lambda: log.read_text().count(TRAINING_STARTS) > started, "training to start")
    except BaseException:
        process.kill()  # a run that trains until killed must not outlive a failed test
        raise
    process.send_signal(getattr(signal, signame))
    assert process.wait(timeout=300) != 0
    return run.info.run_id


@pytest.fixture(scope="module")
def history(tmp_path_factory) -> SimpleNamespace:
    root = tmp_path_factory.mktemp("history")
    project = copy_project(root / "project")
    uri = store_uri(root / "store")
    git(project, "init", "-q")
    git(project, "add", "-A")
    git(project, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "project")

    def ok(*args: str) -> subprocess.CompletedProcess:
        result = kedro_in(project, uri, "run", *args)
        assert result.returncode == 0, result.stderr[-3000:]
        return result

    ok("--pipelines=demo_data,data_processing", f"--params={SMALL_DEMO}")
    ok("--pipelines=train", f"--params={TINY_TRAIN},train.max_epochs=1")
    interrupted = {name: interrupted_training(project, uri, name) for name in SIGNALS}
    ok("--pipelines=embed")
    client = MlflowClient(uri)
    by_name = {}
    for run in runs(client):  # by the pipelines that ran, in any order
        pipelines = sorted(run.data.tags[PIPELINES_TAG].split(","))
        by_name.setdefault("+".join(pipelines), []).append(run)
    return SimpleNamespace(
        project=project,
        client=client,
        runs=by_name,
        interrupted={name: client.get_run(run_id) for name, run_id in interrupted.items()},
        log=(project / "info.log").read_text(),  # unwrapped, unlike the console
    )


@pytest.mark.integration
def test_a_dead_process_is_told_from_a_live_one():
    sleeper = subprocess.Popen(["sleep", "60"])
    identity = process_identity(sleeper.pid)
    tags = {"ped_pipeline.host": socket.gethostname(), PID_TAG: str(sleeper.pid)}
    assert identity is not None
    assert not is_gone({**tags, "ped_pipeline.process": identity})
    assert is_gone({**tags, "ped_pipeline.process": identity + "0"})  # a reused pid
    sleeper.kill()
    sleeper.wait()
    assert process_identity(sleeper.pid) is None
    assert is_gone({**tags, "ped_pipeline.process": identity})


def started_then_sleep(started) -> None:
    started.set()
    time.sleep(60)


def test_a_forked_worker_keeps_the_default_behaviour_on_signals():
    hook = RunStatusHook()
    hook._install_signal_handlers()
    try:
        context = multiprocessing.get_context("fork")
        started = context.Event()
        worker = context.Process(target=started_then_sleep, args=(started,))
        worker.start()
        assert started.wait(timeout=60)
        os.kill(worker.pid, signal.SIGTERM)
        worker.join(timeout=60)
    finally:
        hook._restore_signal_handlers()
    assert worker.exitcode == -signal.SIGTERM  # terminated by the signal, as without the hook


@pytest.mark.integration
@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
def test_an_interrupted_run_is_killed_with_its_reason(history, signame):
    run = history.interrupted[signame]
    assert run.info.status == "KILLED"
    assert run.data.tags[REASON_TAG].startswith(f"interrupted by {signame} during node ")
    assert f"Ended: KILLED, interrupted by {signame}" in run.data.tags["mlflow.note.content"]


@pytest.mark.integration
def test_a_run_whose_process_died_is_marked_killed_at_the_next_start(history):
    run = history.interrupted["SIGKILL"]
    assert run.info.status == "KILLED"
    pid = run.data.tags[PID_TAG]
    assert run.data.tags[REASON_TAG].startswith(f"process {pid} on ")
    assert f"MLflow run {run.info.run_id} ({run.info.run_name}) was left RUNNING" in history.log
    assert all(r.info.status != "RUNNING" for group in history.runs.values() for r in group)


@pytest.mark.integration
def test_the_raw_data_a_run_read_is_recorded(history):
    [run] = history.runs["data_processing+demo_data"]
    raw = history.project / "data" / "01_raw" / "demo"
    files = sorted(raw.rglob("Ped_smoothed_tracks.csv"))
    digest = hashlib.sha256()
    for file in files:  # the documented hash: each recording's key and text, in key order
        digest.update(file.parent.relative_to(raw).as_posix().encode() + b"\0")
        digest.update(file.read_text().encode() + b"\0")
    assert run.data.params["raw_dir"] == "data/01_raw/demo"
    assert run.data.tags["ped_pipeline.raw.path"] == str(raw.resolve())
    assert run.data.tags["ped_pipeline.raw.files"] == str(len(files)) == "2"
    assert run.data.tags["ped_pipeline.raw.sha256"] == digest.hexdigest()
    assert run.data.tags["mlflow.source.git.commit"] == git(history.project, "rev-parse", "HEAD")


@pytest.mark.integration
def test_embed_names_the_runs_that_wrote_what_it_read(history):
    [embed] = history.runs["embed"]
    [trained, *_] = history.runs["train"]  # the finished one, first
    assert trained.info.status == "FINISHED"
    tags, note = embed.data.tags, embed.data.tags["mlflow.note.content"]
    assert tags["ped_pipeline.lineage.encoder_model"] == trained.info.run_id
    link = f"(#/experiments/{trained.info.experiment_id}/runs/{trained.info.run_id})"
    assert f"`encoder_model` from run [{trained.info.run_name}]{link}." in note
    # the interrupted trainings wrote nothing: the pair embed read is the finished run's
    assert tags["ped_pipeline.lineage.encoder_normalisation"] == trained.info.run_id
    assert "(KILLED)" not in note
    [processed] = history.runs["data_processing+demo_data"]
    assert tags["ped_pipeline.lineage.chunks"] == processed.info.run_id
