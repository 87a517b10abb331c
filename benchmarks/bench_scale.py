"""Ray against the local process pool on the same cores (docs/scale.md), JSON out.

    python benchmarks/bench_scale.py [--cores 2] [--folds 10] [--trials 8] [--concurrent 2]
                                     [--epochs 4] [--d-model 32] [--out benchmarks/results/bench_scale.json]

1. Ray's start-up: ``ray.init`` of a local Ray with ``--cores`` CPUs, and its first task.
2. The ``--folds``-fold cross-validated SinD evaluation (baseline, labeling, raw_clusters with
   spaces fitted per fold, physics; the sind environment's Changchun and Chongqing) with ``reachability.backend:
   process`` and ``ray`` on the same cores (Ray already started, so the ratio is the map's own
   overhead); the two frames are checked identical (but the measured ``time_s``).
3. A ``--trials``-trial encoder search (Optuna, ASHA, ``--concurrent`` trials of 1 CPU at once,
   ``--epochs`` epochs, a ``--d-model`` encoder) on the sample's train / validation tracks, every
   trial logged to a throw-away MLflow store under a parent run; beside it one trial's fit alone,
   for the sequential estimate.

The sample is processed first in a temp project copy (``kedro run --env=sind
--pipelines=data_processing``). The process pins itself (and so Ray's workers) to ``--cores`` CPUs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SIND = ROOT / "data" / "sind" / "01_raw"
LAYERS = ("02_intermediate", "03_primary", "04_feature", "05_model_input", "08_reporting")


def process_sample(folder: Path, env: dict[str, str]) -> Path:
    """The SinD sample through data_processing in a project copy; returns its data folder."""
    shutil.copy(ROOT / "pyproject.toml", folder / "pyproject.toml")
    shutil.copytree(ROOT / "conf", folder / "conf", ignore=shutil.ignore_patterns("local"))
    (folder / "conf" / "local").mkdir()
    (folder / "src").mkdir()
    for layer in LAYERS:
        (folder / "data" / "sind" / layer).mkdir(parents=True)
    subprocess.run(
        [sys.executable, "-m", "kedro", "run", "--env=sind", "--pipelines=data_processing"]
        + [f"--params=raw_dir={SIND}"],
        cwd=folder,
        env=env,
        check=True,
        capture_output=True,
    )
    return folder / "data" / "sind"


def main() -> None:  # noqa: PLR0914 (one measurement after the other)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cores", type=int, default=2)
    parser.add_argument("--folds", type=int, default=10)
    parser.add_argument("--trials", type=int, default=8)
    parser.add_argument("--concurrent", type=int, default=2)
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument("--d-model", type=int, default=32)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/bench_scale.json")
    args = parser.parse_args()

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, sorted(os.sched_getaffinity(0))[: args.cores])
    folder = Path(tempfile.mkdtemp(prefix="bench_scale_"))
    env = {
        **os.environ,
        "MLFLOW_TRACKING_URI": f"sqlite:///{folder / 'mlflow.db'}",
        "KEDRO_DISABLE_TELEMETRY": "1",
        "MLFLOW_DISABLE_TELEMETRY": "true",
        "RAY_USAGE_STATS_ENABLED": "0",
    }
    os.environ.update(env)
    try:
        result = run(args, folder)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    text = json.dumps(result, indent=2)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text + "\n")
    print(text)  # noqa: T201 (the benchmark's output)


def run(args: argparse.Namespace, folder: Path) -> dict:  # noqa: PLR0914
    import mlflow
    import pandas as pd
    import ray
    import yaml

    from ped_pipeline.evaluation.fold_encoder import EncoderTraining
    from ped_pipeline.parallel.runtime import ensure_ray
    from ped_pipeline.reachability import ReachabilityOptions
    from ped_pipeline.scale.search import TuneSettings, encoder_mse, run_search, search_data
    from ped_pipeline.selection.clusters import cluster_resources
    from ped_pipeline.selection.engine import run_methods
    from ped_pipeline.selection.instances import build_instances
    from ped_pipeline.selection.methods import methods
    from ped_pipeline.selection.oracle import label_chunks
    from ped_pipeline.selection.regions import intersection_regions
    from ped_pipeline.selection.settings import SelectionSettings

    project = folder / "project"
    project.mkdir()
    started = time.perf_counter()
    data = process_sample(project, dict(os.environ))
    processing_s = time.perf_counter() - started
    chunks = pd.read_parquet(data / "05_model_input/chunks.parquet")
    split = pd.read_parquet(data / "05_model_input/track_split.parquet")
    tracks = pd.read_parquet(data / "03_primary/tracks.parquet")
    conf = {
        name: yaml.safe_load((ROOT / f"conf/base/parameters_{name}.yml").read_text())[name]
        for name in ("train", "cluster", "reachability", "evaluation", "tune")
    }
    sind = {
        name: yaml.safe_load((ROOT / f"conf/sind/parameters_{name}.yml").read_text())
        for name in ("data_processing", "reachability")
    }
    labels = label_chunks(
        chunks, intersection_regions(sind["data_processing"]["intersections"], SIND, ROOT)
    )
    instances = build_instances(tracks, None)

    # 1. Ray's start-up
    started = time.perf_counter()
    ensure_ray("bench", num_cpus=args.cores)
    init_s = time.perf_counter() - started
    started = time.perf_counter()
    ray.get(ray.remote(lambda: None).remote())
    first_task_s = time.perf_counter() - started

    # 2. the cross-validated evaluation, process pool then Ray
    evaluation, frames = {}, {}
    for backend in ("process", "ray"):
        settings = SelectionSettings.from_params(
            {
                **conf["reachability"],
                **sind["reachability"]["reachability"],  # the sind environment's intersections
                "methods": ["baseline", "labeling", "raw_clusters", "physics"],
                "cv_folds": args.folds,
                "n_jobs": args.cores,
                "progress": False,
                "backend": backend,
            }
        )
        resources = cluster_resources(
            method_params={},
            cluster_params=conf["cluster"],
            embeddings=None,
            track_split=split,
            cv_folds=args.folds,
        )
        started = time.perf_counter()
        frames[backend] = run_methods(
            instances,
            chunks,
            split,
            labels,
            settings=settings,
            options=ReachabilityOptions(**conf["reachability"]["options"]),
            methods=methods(resources),
        )
        evaluation[f"{backend}_s"] = time.perf_counter() - started
    identical = (
        frames["process"].drop(columns="time_s").equals(frames["ray"].drop(columns="time_s"))
    )
    evaluation |= {
        "rows": len(frames["process"]),
        "instances": int(frames["process"]["instance_id"].nunique()),
        "ray_over_process": evaluation["ray_s"] / evaluation["process_s"],
        "identical_rows": bool(identical),
    }

    # 3. the encoder search
    train = {
        **conf["train"],
        "max_epochs": args.epochs,
        "progress": False,
        "model": {
            **conf["train"]["model"],
            "d_model": args.d_model,
            "n_heads": 4,
            "n_layers": 1,
            "d_ff": 2 * args.d_model,
        },
    }
    base = {**{k: conf[k] for k in ("cluster", "reachability", "evaluation")}, "train": train}
    tune = TuneSettings.from_params(
        {
            **conf["tune"],
            "num_samples": args.trials,
            "max_concurrent_trials": args.concurrent,
            "ray": {"num_cpus": args.cores},
        }
    )
    search = search_data(chunks, split, None, train, tune.objective)
    started = time.perf_counter()
    encoder_mse({**train, "num_threads": 1}, search)
    one_trial_s = time.perf_counter() - started
    mlflow.set_tracking_uri(os.environ["MLFLOW_TRACKING_URI"])
    experiment = mlflow.create_experiment("bench_scale")
    parent = mlflow.MlflowClient().create_run(experiment).info.run_id
    started = time.perf_counter()
    outcome = run_search(
        tune,
        base,
        search,
        tracking_uri=os.environ["MLFLOW_TRACKING_URI"],
        experiment_name="bench_scale",
        parent_run_id=parent,
    )
    search_s = time.perf_counter() - started
    trials = outcome.trials
    ray.shutdown()
    training = EncoderTraining.from_tables(chunks, split, train)
    return {
        "benchmark": "bench_scale",
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": args.cores},
        "versions": {"ray": ray.__version__, "python": platform.python_version()},
        "sample_processing_s": processing_s,
        "ray_startup": {"init_s": init_s, "first_task_s": first_task_s},
        "evaluation": {"folds": args.folds, "methods": 4, **evaluation},
        "encoder_search": {
            "trials": args.trials,
            "concurrent": args.concurrent,
            "epochs": args.epochs,
            "d_model": args.d_model,
            "train_chunks": int((training.split == "train").sum()),
            "validation_chunks": int((training.split == "validation").sum()),
            "wall_s": search_s,
            "one_trial_alone_s": one_trial_s,
            "sequential_estimate_s": one_trial_s * args.trials,
            "finished": int((trials["status"] == "TERMINATED").sum()),
            "failed": int((trials["status"] == "ERROR").sum()),
            "stopped_early_by_asha": int((trials["epochs"] < args.epochs).sum()),
            "best_objective": outcome.best_objective,
        },
    }


if __name__ == "__main__":
    main()
