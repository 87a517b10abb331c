"""One run per data root, and fitted artifacts that belong together, through real ``kedro run``s
on one project copy: demo + data_processing → train → an overlapping second run (refused) and a
waiting one (runs once the first is killed) → a training killed between its saves → embed → a
normalisation from another fit, 64 flipped bytes in the model → cv_folds above the tracks.
"""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest
from conftest import KEDRO_SERVER
from forked_kedro import ForkedRun
from hook_runs import SMALL_DEMO, TINY_TRAIN, copy_project, kedro_env, kedro_in, store_uri, wait_for

from ped_pipeline.hooks.data_root import WAIT_VARIABLE

pytestmark = pytest.mark.integration  # real kedro runs (about 7 min on 2 free cores)

TRAINING_STARTS = "Running node: train_encoder_node"
LONG_TRAIN = f"--params={TINY_TRAIN},train.max_epochs=100000"  # patience 0: trains until killed


def start(project: Path, uri: str, name: str, *args: str, **env: str) -> ForkedRun:
    """``kedro run <args>`` as a real process (forked from the kedro server), its output in
    ``project/<name>.out``."""
    out = project / f"{name}.out"
    return KEDRO_SERVER.start(["run", *args], project, {**kedro_env(uri), **env}, out, out)


def output(project: Path, name: str) -> str:
    """The run's console output, words joined (Rich wraps long log lines)."""
    return " ".join((project / f"{name}.out").read_text().split())


def error_line(result: subprocess.CompletedProcess) -> str:
    """The one ``Error:`` line a refused run ends with (Rich may wrap it: joined)."""
    text = result.stdout + result.stderr
    assert "Traceback" not in text, text[-3000:]
    return " ".join(text[text.index("Error: ") :].split())


def fit_id(path: Path) -> str:
    return json.loads(Path(f"{path}.stamp.json").read_text())["fit_id"]


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> SimpleNamespace:
    root = tmp_path_factory.mktemp("data_root")
    project = copy_project(root / "project")
    uri = store_uri(root / "store")
    ns = SimpleNamespace(project=project, uri=uri, models=project / "data" / "06_models")

    def ok(*args: str) -> subprocess.CompletedProcess:
        result = kedro_in(project, uri, "run", *args)
        assert result.returncode == 0, (result.stdout + result.stderr)[-3000:]
        return result

    ns.ok = ok
    ok("--pipelines=demo_data,data_processing", f"--params={SMALL_DEMO}")
    ok("--pipelines=train", f"--params={TINY_TRAIN},train.max_epochs=1")
    ns.first_fit = root / "first_fit"  # this fit's normalisation: another fit's for later tests
    ns.first_fit.mkdir()
    for name in ("encoder_normalisation.json", "encoder_normalisation.json.stamp.json"):
        shutil.copy(ns.models / name, ns.first_fit / name)
    return ns


def test_a_second_run_is_refused_and_a_waiting_one_runs_when_the_first_ends(project):
    p, uri = project.project, project.uri
    embeddings_stamp = p / "data/07_model_output/embeddings.parquet.stamp.json"
    assert not embeddings_stamp.exists()
    first = start(p, uri, "first", "--pipelines=train", LONG_TRAIN)
    try:
        wait_for(lambda: TRAINING_STARTS in output(p, "first"), "the first run to train")
        second = kedro_in(p, uri, "run", "--pipelines=data_processing")
        assert second.returncode != 0
        line = error_line(second)
        assert f"data root {p / 'data'} is in use by kedro run" in line
        assert f"(pid {first.pid} on" in line and WAIT_VARIABLE in line
        waiting = start(p, uri, "waiting", "--pipelines=embed", **{WAIT_VARIABLE: "300"})
        wait_for(lambda: "is in use by kedro run" in output(p, "waiting"), "the third run to wait")
        assert waiting.poll() is None  # still waiting
    except BaseException:
        first.kill()  # it trains until killed: it must not outlive a failed test
        raise
    first.send_signal(signal.SIGKILL)  # during training: neither file of the pair was rewritten
    first.wait(timeout=60)
    assert waiting.wait(timeout=300) == 0, output(p, "waiting")[-3000:]
    assert embeddings_stamp.is_file()  # the waiting run embedded with the (whole) pair


def test_a_training_killed_between_its_saves_leaves_a_pair_that_embed_refuses(project):
    """SIGKILL as soon as the new normalisation is on disk: when the kill came before the model was
    replaced, embed refuses the pair naming both files; when it came after, the pair is whole."""
    p, uri, models = project.project, project.uri, project.models
    before = fit_id(models / "encoder_model.pt")
    run = start(p, uri, "killed", "--pipelines=train", f"--params={TINY_TRAIN},train.max_epochs=1")
    stamp = models / "encoder_normalisation.json.stamp.json"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and run.poll() is None:
        try:
            if json.loads(stamp.read_text())["fit_id"] != before:
                break
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.001)
    os.kill(run.pid, signal.SIGKILL)
    run.wait(timeout=60)
    model_fit, normalisation_fit = (
        fit_id(models / "encoder_model.pt"),
        fit_id(stamp.parent / "encoder_normalisation.json"),
    )
    embed = kedro_in(p, uri, "run", "--pipelines=embed")
    if model_fit != normalisation_fit:
        assert embed.returncode != 0
        line = error_line(embed)
        assert "encoder_model.pt (fit" in line and "encoder_normalisation.json (fit" in line
        assert "do not belong together" in line
    else:  # the kill came after both were replaced: a whole pair of the killed run
        assert embed.returncode == 0, (embed.stdout + embed.stderr)[-3000:]
    logging.getLogger(__name__).info(
        f"kill landed {'between' if model_fit != normalisation_fit else 'after'} the saves"
    )


def test_a_normalisation_of_another_fit_is_refused_naming_both_files(project):
    models = project.models
    project.ok("--pipelines=train", f"--params={TINY_TRAIN},train.max_epochs=1")
    kept = project.first_fit  # the normalisation of the fixture's training: another fit
    assert fit_id(kept / "encoder_normalisation.json") != fit_id(models / "encoder_model.pt")
    project.ok("--pipelines=embed")
    whole = project.project / "whole"
    whole.mkdir()
    for name in ("encoder_normalisation.json", "encoder_normalisation.json.stamp.json"):
        shutil.copy(models / name, whole / name)
        shutil.copy(kept / name, models / name)  # what a killed run leaves: one file rewritten
    embed = kedro_in(project.project, project.uri, "run", "--pipelines=embed")
    assert embed.returncode != 0
    line = error_line(embed)
    assert re.search(
        r"encoder_model\.pt \(fit \S+\) and \S*encoder_normalisation\.json \(fit \S+\) do not "
        r"belong together",
        line,
    ), line
    for name in ("encoder_normalisation.json", "encoder_normalisation.json.stamp.json"):
        shutil.copy(whole / name, models / name)  # the pair whole again, for the next tests


def test_flipped_bytes_in_the_model_are_refused(project):
    model = project.models / "encoder_model.pt"  # of a whole pair (the tests above leave one)
    whole = model.read_bytes()
    data = bytearray(whole)
    middle = len(data) // 2
    data[middle : middle + 64] = bytes(b ^ 0xFF for b in data[middle : middle + 64])
    model.write_bytes(bytes(data))
    embed = kedro_in(project.project, project.uri, "run", "--pipelines=embed")
    assert embed.returncode != 0
    line = error_line(embed)
    assert "encoder_model.pt does not match its fit stamp" in line
    assert "encoder_model.pt.stamp.json" in line
    model.write_bytes(whole)  # the pair whole again, for the next tests


def test_cv_folds_above_the_number_of_tracks_is_refused(project):
    split = pd.read_parquet(project.project / "data/05_model_input/track_split.parquet")
    n_tracks = split["track_id"].str.replace(r"~\d+$", "", regex=True).nunique()
    result = kedro_in(  # one run: the stages before reachability write what it reads
        project.project,
        project.uri,
        "run",
        "--pipelines=embed,cluster,reachability",
        f"--params=reachability.cv_folds={n_tracks + 1}",
    )
    assert result.returncode != 0
    line = error_line(result)
    assert f"reachability.cv_folds={n_tracks + 1} exceeds the {n_tracks} tracks" in line
