"""Imports run one way (docs/architecture.md, "Packages and their layers"): the import-linter
contracts of pyproject.toml hold, and the core and the Python predictor work without Kedro or click.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

from ped_pipeline.clustering import chunk_history, fit_raw_space
from ped_pipeline.predict import read_track_file
from ped_pipeline.predict.bundle import assemble_bundle, write_bundle
from ped_pipeline.predict.predictor import Predictor
from ped_pipeline.selection.instances import build_instances
from ped_pipeline.selection.oracle import label_chunks
from ped_pipeline.selection.regions import intersection_regions

pytestmark = pytest.mark.integration  # subprocesses (and sind_processed's Kedro run)

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
# The packages below datasets, hooks and pipelines: no Kedro (the forbidden contract) and no click.
CORE = (
    "constants",
    "errors",
    "progress",
    "plotting",
    "logs",
    "reachability",
    "trajectories",
    "masking",
    "encoder",
    "clustering",
    "parallel",
    "selection",
    "evaluation",
    "demo",
    "predict",
    "scale",
)
BLOCKED = ("kedro", "kedro_datasets", "kedro_mlflow", "click")
SIND_FILE = Path("Changchun/changchun_pudong_507_009/Ped_smoothed_tracks.csv")


def conf(name: str) -> dict:
    return yaml.safe_load((ROOT / "conf/base" / f"parameters_{name}.yml").read_text())[name]


def test_the_import_contracts_hold():
    result = subprocess.run(
        [sys.executable, "-c", "from importlinter.cli import lint_imports_command as c; c()"],
        cwd=ROOT,
        env={
            **os.environ,
            "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]),
        },
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    assert "0 broken" in result.stdout


# Run with kedro, kedro_datasets, kedro_mlflow and click unimportable: every module of the core
# packages imports (the CLI module predict.cli is click's), a predictor folder is read and written
# again, and the copy answers as the folder does.
WITHOUT_KEDRO = """
import importlib, json, pkgutil, sys

class Blocked:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {blocked}:
            raise ImportError(f"{{name}} is blocked in this test", name=name)
        return None

sys.meta_path.insert(0, Blocked())
for package in {core}:
    module = importlib.import_module(f"ped_pipeline.{{package}}")
    for found in pkgutil.walk_packages(getattr(module, "__path__", []), f"{{module.__name__}}."):
        if found.name != "ped_pipeline.predict.cli":
            importlib.import_module(found.name)

from ped_pipeline.predict import Predictor, read_track_file
from ped_pipeline.predict.bundle import read_bundle, write_bundle

folder, copy, track_file = sys.argv[1:4]
write_bundle(read_bundle(folder), copy)
track = read_track_file(track_file, track_id="{track_id}")
answers = Predictor.from_folder(copy).predict(track, methods=["raw_clusters", "physics"])
print(json.dumps([answer.to_dict() for answer in answers]))
print(sorted(name for name in sys.modules if name.split(".")[0] in {blocked}))
"""


def test_the_core_and_the_predictor_work_without_kedro_and_click(
    sind_processed, sind_root: Path, tmp_path: Path
):
    # a predictor folder from core calls on the data_processing outputs (no encoder: raw clusters)
    chunks, split = sind_processed.chunks, sind_processed.track_split
    _, raw = fit_raw_space(chunks, chunk_history(chunks, split), conf("cluster"))
    regions_conf = {"Changchun": {"regions": str(ROOT / "conf/sind/regions/Changchun.geojson")}}
    regions = intersection_regions(regions_conf, sind_root, ROOT)
    parameters = {
        "reachability": {**conf("reachability"), "intersections": ["Changchun"]},
        "cluster": conf("cluster"),
        "evaluation": conf("evaluation"),
        "embed": conf("embed"),
        "intersections": ["Changchun"],
    }
    bundle = assemble_bundle(
        chunks=chunks,
        track_split=split,
        chunk_labels=label_chunks(chunks, regions),
        instances=build_instances(sind_processed.tracks, None),
        regions={name: regions[name] for name in regions_conf},
        parameters=parameters,
        raw_standardiser=raw.standardiser.to_dict(),
        raw_index=raw.index,
    )
    folder = write_bundle(bundle, tmp_path / "predictor")
    track_file = sind_root / SIND_FILE
    track_id = read_track_file(track_file)[0].pedestrian
    expected = Predictor.from_folder(folder).predict(
        read_track_file(track_file, track_id=track_id), methods=["raw_clusters", "physics"]
    )

    script = WITHOUT_KEDRO.format(blocked=set(BLOCKED), core=CORE, track_id=track_id)
    result = subprocess.run(
        [
            sys.executable,
            "-c",
            textwrap.dedent(script),
            str(folder),
            str(tmp_path / "copy"),
            str(track_file),
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-4000:]
    answers, imported = result.stdout.strip().splitlines()[-2:]
    assert imported == "[]"
    answers = json.loads(answers)
    assert [a["method"] for a in answers] == ["raw_clusters", "physics"]
    assert all(len(a["sets"]) == 48 for a in answers)
    assert answers == json.loads(json.dumps([answer.to_dict() for answer in expected]))
