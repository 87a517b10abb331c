"""Wall time of README command (a), `kedro run --pipelines=demo`, in a fresh project copy (JSON out).

    python benchmarks/bench_default_run.py [--cores 2] [--params demo.n_pedestrians=300]
                                           [--pipelines demo_data,data_processing] [--keep]

Copies pyproject.toml, conf/ (without conf/local) and src/ into a temp folder with empty data
layers and a throw-away MLflow store, pins the run to ``--cores`` CPUs (threads of numpy/torch
too), runs ``python -m kedro run`` there and writes the result to
benchmarks/results/bench_default_run.json (and stdout): wall time, exit status, the demo's size
and behaviour counts, the chunk count, and whether an MLflow run was recorded.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
LAYERS = (
    "01_raw",
    "02_intermediate",
    "03_primary",
    "04_feature",
    "05_model_input",
    "06_models",
    "07_model_output",
    "08_reporting",
)


def copy_project(target: Path) -> None:
    shutil.copy(ROOT / "pyproject.toml", target / "pyproject.toml")
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "local")
    shutil.copytree(ROOT / "conf", target / "conf", ignore=ignore)
    (target / "conf" / "local").mkdir()
    shutil.copytree(ROOT / "src", target / "src", ignore=ignore)
    for layer in LAYERS:
        (target / "data" / layer).mkdir(parents=True)


def pin_to(cores: int):
    """A preexec function that restricts the child to the first ``cores`` CPUs it may use."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    allowed = sorted(os.sched_getaffinity(0))[:cores]
    return lambda: os.sched_setaffinity(0, allowed)


def run_environment(project: Path, cores: int) -> dict[str, str]:
    """The environment of a run in ``project``: no telemetry, its own MLflow store, ``cores``
    threads for numpy and torch."""
    threads = str(cores)
    return {
        **os.environ,
        "KEDRO_DISABLE_TELEMETRY": "1",
        "MLFLOW_DISABLE_TELEMETRY": "true",
        "MLFLOW_TRACKING_URI": f"sqlite:///{project / 'mlflow.db'}",
        "OMP_NUM_THREADS": threads,
        "MKL_NUM_THREADS": threads,
        "OPENBLAS_NUM_THREADS": threads,
    }


def summary(project: Path) -> dict:
    """Sizes of what the run produced (whatever stages exist)."""
    out: dict = {}
    data = project / "data"
    frames = data / "01_raw/demo/ground_truth_frames.parquet"
    if frames.is_file():
        truth = pd.read_parquet(frames, columns=["track_id", "behaviour"]).drop_duplicates(
            "track_id"
        )
        out["demo_pedestrians"] = int(len(truth))
        out["demo_behaviours"] = {
            str(k): int(v) for k, v in truth["behaviour"].value_counts().sort_index().items()
        }
    chunks = data / "05_model_input/chunks.parquet"
    if chunks.is_file():
        table = pd.read_parquet(chunks, columns=["chunk_id", "is_padding"])
        out["chunks"] = int(table["chunk_id"].nunique())
        out["full_chunks"] = int((~table.groupby("chunk_id")["is_padding"].any()).sum())
    store = project / "mlflow.db"
    if store.is_file():
        with sqlite3.connect(store) as db:
            out["mlflow_runs"] = int(db.execute("SELECT count(*) FROM runs").fetchone()[0])
    out["outputs"] = sorted(str(p.relative_to(data)) for p in data.rglob("*") if p.is_file())[:200]
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cores", type=int, default=2, help="CPUs the run may use (default 2)")
    parser.add_argument("--params", default="", help="passed to kedro run --params")
    parser.add_argument("--env", default="", help="passed to kedro run --env")
    parser.add_argument(
        "--pipelines", default="demo", help="passed to kedro run --pipelines (default: demo)"
    )
    parser.add_argument(
        "--output", type=Path, default=ROOT / "benchmarks/results/bench_default_run.json"
    )
    parser.add_argument(
        "--keep", action="store_true", help="keep the temp project and print its path"
    )
    args = parser.parse_args()

    project = Path(tempfile.mkdtemp(prefix="ped_pipeline_bench_"))
    copy_project(project)
    env = run_environment(project, args.cores)
    command = [sys.executable, "-m", "kedro", "run"]
    command += [f"--params={args.params}"] if args.params else []
    command += [f"--env={args.env}"] if args.env else []
    command += [f"--pipelines={args.pipelines}"] if args.pipelines else []
    start = time.perf_counter()
    result = subprocess.run(
        command,
        cwd=project,
        env=env,
        capture_output=True,
        text=True,
        preexec_fn=pin_to(args.cores),
        check=False,
    )
    wall = time.perf_counter() - start

    report = {
        "benchmark": "kedro run in a fresh project copy"
        + (" (the whole demo pipeline)" if args.pipelines == "demo" else ""),
        "command": " ".join(["kedro", *command[3:]]),
        "wall_s": round(wall, 1),
        "limit_s": 600,
        "within_limit": result.returncode == 0 and wall <= 600,
        "returncode": result.returncode,
        "cores": args.cores,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "machine": platform.machine(),
        "when": datetime.now(UTC).isoformat(timespec="seconds"),
        **summary(project),
    }
    if result.returncode != 0:
        report["stderr_tail"] = (result.stdout + result.stderr)[-4000:]
    if args.keep:
        report["project"] = str(project)
    else:
        shutil.rmtree(project, ignore_errors=True)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps({k: v for k, v in report.items() if k != "outputs"}, indent=2))  # noqa: T201
    return result.returncode


if __name__ == "__main__":
    raise SystemExit(main())
