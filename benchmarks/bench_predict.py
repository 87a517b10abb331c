"""Predictor latency and size: per pedestrian p50/p95 in-process and over HTTP (JSON out).

    python benchmarks/bench_predict.py [--repeats 200] [--target-columns 15000]
                                       [--out benchmarks/results/bench_predict.json]

Builds its own small model: a fresh copy of the project in a temp folder, ``kedro run --env=sind``
on the SinD sample (data/sind/01_raw) with ``train.max_epochs=2`` and a throw-away sqlite MLflow
store. Then, on one core (torch and BLAS threads 1):

* in-process: ``Predictor.predict`` of the default method (``transformer_clusters``) and of
  ``raw_clusters``, batches of 1 and 32, at least ``--repeats`` predictions per pedestrian each;
  with the run's history, and with the history replicated (every chunk copied with new ids, each
  cluster's members with it) until the default method's mean T ≈ ``--target-columns``;
* over HTTP: ``mlflow models serve -m runs:/<id>/reachable_sets_predictor --env-manager local``
  on a free loopback port, the same batches (default history);
* the model's size on disk (its downloaded artifacts) and the server's resident memory.

Times are per pedestrian (call time / batch size), in ms. Keys ending in ``_p95_ms`` are the
targets' figures (docs/benchmarks.md: in-process p95 ≤ 20 ms); server ones contain ``http``.
In-process figures come twice: wall clock, and ``_cpu_`` the process's CPU time (what one free
core takes: on a shared machine the wall clock also counts the waits for a core; the load
average at start and end says how shared it was).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

for _name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
os.environ.setdefault("KEDRO_DISABLE_TELEMETRY", "1")
os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SIND = ROOT / "data" / "sind" / "01_raw"
LAYERS = ("01_raw", "02_intermediate", "03_primary", "04_feature", "05_model_input",
          "06_models", "07_model_output", "08_reporting")  # fmt: skip
FEATURES = ["x", "y", "vx", "vy", "ax", "ay"]
METHODS = ("transformer_clusters", "raw_clusters")
BATCHES = (1, 32)


def build_run(work: Path) -> tuple[Path, str]:
    """A fresh project copy and its small SinD run: (project, run id)."""
    project = work / "project"
    project.mkdir(parents=True)
    shutil.copy(ROOT / "pyproject.toml", project / "pyproject.toml")
    shutil.copytree(ROOT / "conf", project / "conf", ignore=shutil.ignore_patterns("local"))
    (project / "conf" / "local").mkdir()
    (project / "src").mkdir()
    for layer in LAYERS:
        (project / "data" / layer).mkdir(parents=True)
    params = f"raw_dir={SIND},train.max_epochs=2"
    subprocess.run(
        [sys.executable, "-m", "kedro", "run", "--env=sind", f"--params={params}"],
        cwd=project, check=True, capture_output=True, text=True,
    )  # fmt: skip
    import mlflow

    experiment = mlflow.get_experiment_by_name("ped_pipeline_sind")
    runs = mlflow.search_runs([experiment.experiment_id], order_by=["start_time DESC"])
    return project, str(runs.iloc[0]["run_id"])


def percentiles(ms: list[float]) -> dict[str, float]:
    return {"p50_ms": float(np.percentile(ms, 50)), "p95_ms": float(np.percentile(ms, 95))}


def time_calls(call, batches: list, repeats: int) -> tuple[list[float], list[float]]:
    """Per-pedestrian ms of ``call(batch)`` over the batches (cycled) until ``repeats``
    pedestrians: (wall clock, this process's CPU time). On a shared machine the CPU time is what
    one free core would take; the wall clock includes waiting for a core."""
    call(batches[0])  # warm-up (first embedding, caches)
    wall, cpu, done, i = [], [], 0, 0
    while done < repeats:
        batch = batches[i % len(batches)]
        start, start_cpu = time.perf_counter(), time.process_time()
        call(batch)
        wall.append(1000 * (time.perf_counter() - start) / len(batch))
        cpu.append(1000 * (time.process_time() - start_cpu) / len(batch))
        done, i = done + len(batch), i + 1
    return wall, cpu


def replicated(predictor, copies: int):
    """The predictor with every history chunk copied ``copies`` times (new ids) and each
    cluster's members extended by their copies: the selected history grows ``copies``-fold."""
    from ped_pipeline.selection.history import HistoryBank

    ctx = predictor.context
    bank = ctx.bank
    n = len(bank)
    suffix = np.repeat(np.arange(copies), n).astype(str)
    big = HistoryBank(
        np.char.add(np.tile(bank.chunk_id.astype(str), copies), np.char.add("@", suffix)),
        np.tile(bank.track_id, copies),
        np.tile(bank.intersection, copies),
        np.tile(bank.matched, (copies, 1, 1)),
        np.tile(bank.continuation, (copies, 1, 1)),
        np.tile(bank.has_continuation, copies),
        np.tile(bank.lines, copies),
        np.tile(bank.bounds, (copies, 1)),
        None if bank.label is None else np.tile(bank.label, copies),
    )
    state = dict(ctx.state)
    for name in METHODS:
        if name in state:
            space = state[name].space
            members = {c: (m[None, :] + n * np.arange(copies)[:, None]).ravel()
                       for c, m in space.members.items()}  # fmt: skip
            state[name] = replace(
                state[name],
                space=replace(space, members=members),
                reference_heading=np.tile(state[name].reference_heading, copies),
            )
    return replace(predictor, context=replace(ctx, bank=big, state=state))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rss_mb(pid: int) -> float:
    """Resident memory of a process and its children (MB), from /proc."""
    total, stack = 0, [pid]
    while stack:
        p = stack.pop()
        try:
            status = Path(f"/proc/{p}/status").read_text()
            total += int(
                next(line for line in status.splitlines() if line.startswith("VmRSS")).split()[1]
            )
            children = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except (OSError, StopIteration):
            continue
        stack += [int(c) for c in children]
    return total / 1024


def serve(project: Path, run_id: str, log: Path) -> tuple[subprocess.Popen, str]:
    from ped_pipeline.predict.predictor import MODEL_NAME

    port = free_port()
    server = subprocess.Popen(
        ["mlflow", "models", "serve", "-m", f"runs:/{run_id}/{MODEL_NAME}", "--env-manager",
         "local", "-h", "127.0.0.1", "-p", str(port), "-w", "1"],
        cwd=project, start_new_session=True, stdout=log.open("w"), stderr=subprocess.STDOUT,
        env={**os.environ, "KEDRO_LOGGING_CONFIG": "conf/logging_serving.yml"},  # as documented
    )  # fmt: skip
    deadline = time.monotonic() + 300
    while True:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/ping", timeout=2):
                return server, f"http://127.0.0.1:{port}/invocations"
        except OSError:
            if server.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("server did not start:\n" + log.read_text()[-3000:])
            time.sleep(1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--target-columns", type=int, default=15000)
    parser.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "bench_predict.json"
    )
    on_one_core_in_temp_folder(run, parser.parse_args(), "bench_predict_")


def on_one_core_in_temp_folder(
    run: Callable[[argparse.Namespace, Path], None], args: argparse.Namespace, prefix: str
) -> None:
    """``run(args, work)`` with torch at one thread, ``work`` a temp folder removed afterwards
    (bench_predict and bench_frame)."""
    import torch

    torch.set_num_threads(1)
    work = Path(tempfile.mkdtemp(prefix=prefix))
    try:
        run(args, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def run(args: argparse.Namespace, work: Path) -> None:
    """The whole benchmark in the temp folder ``work``."""
    os.environ["MLFLOW_TRACKING_URI"] = f"sqlite:///{work / 'mlflow.db'}"
    started = time.perf_counter()
    project, run_id = build_run(work)
    build_s = time.perf_counter() - started

    from ped_pipeline.predict import read_track_file
    from ped_pipeline.predict.predictor import Predictor

    folder = project / "data" / "sind" / "07_model_output" / "predictor"
    predictor = Predictor.from_folder(folder)
    files = sorted(SIND.rglob("Ped_smoothed_tracks.csv"))
    # SinD's intersections share coordinates: each file's is the folder below 01_raw.
    observed = [
        o for f in files for o in read_track_file(f, intersection=f.relative_to(SIND).parts[0])
    ]
    singles = [[o] for o in observed]
    batches = [observed[i : i + 32] for i in range(0, len(observed) - 31, 32)] or [observed]
    result: dict = {
        "machine": platform.platform(),
        "cpu_threads": 1,
        "build_run_s": round(build_s, 1),
        "pedestrians": len(observed),
        "repeats": args.repeats,
        "load_average_at_start": round(os.getloadavg()[0], 2),
    }

    histories = {"default": predictor}
    answers = predictor.predict(observed, methods=[METHODS[0]])
    mean_t = float(np.mean([a.T for a in answers if a.T])) if any(a.T for a in answers) else 0.0
    copies = max(1, round(args.target_columns / mean_t)) if mean_t else 1
    histories["replicated"] = replicated(predictor, copies)
    for label, model in histories.items():
        used = model.predict(observed, methods=[METHODS[0]])
        result[f"{label}_history_mean_T"] = float(np.mean([a.T for a in used]))
        for method in METHODS:
            for size in BATCHES:
                wall, cpu = time_calls(
                    lambda b, m=model, name=method: m.predict(b, methods=[name]),
                    singles if size == 1 else batches,
                    args.repeats,
                )
                name = f"inprocess_{label}_{method}_batch{size}"
                for key, value in percentiles(wall).items():
                    result[f"{name}_{key}"] = round(value, 3)
                for key, value in percentiles(cpu).items():
                    result[f"{name}_cpu_{key}"] = round(value, 3)
    result["history_copies"] = copies

    log = work / "server.log"
    server, url = serve(project, run_id, log)
    try:

        def post(batch) -> None:
            table = pd.concat(
                [
                    pd.DataFrame(o.past, columns=FEATURES).assign(
                        pedestrian=o.pedestrian, intersection=o.intersection
                    )
                    for o in batch
                ]
            )
            body = json.dumps({"dataframe_split": table.to_dict(orient="split", index=False)})
            request = urllib.request.Request(
                url, body.encode(), {"Content-Type": "application/json"}
            )
            with urllib.request.urlopen(request, timeout=120) as response:
                response.read()

        for size in BATCHES:
            ms, _ = time_calls(post, singles if size == 1 else batches, args.repeats)
            for key, value in percentiles(ms).items():
                result[f"http_default_{METHODS[0]}_batch{size}_{key}"] = round(value, 3)
        result["http_server_rss_mb"] = round(rss_mb(server.pid), 1)
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)

    import mlflow

    from ped_pipeline.predict.predictor import MODEL_NAME

    model_dir = Path(
        mlflow.artifacts.download_artifacts(
            f"runs:/{run_id}/{MODEL_NAME}", dst_path=str(work / "model")
        )
    )
    result["model_size_mb"] = round(
        sum(p.stat().st_size for p in model_dir.rglob("*") if p.is_file()) / 2**20, 2
    )
    result["predictor_folder_mb"] = round(
        sum(p.stat().st_size for p in folder.iterdir()) / 2**20, 2
    )
    result["load_average_at_end"] = round(os.getloadavg()[0], 2)
    result["total_s"] = round(time.perf_counter() - started, 1)
    text = json.dumps(result, indent=1)
    print(text)  # noqa: T201
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)


if __name__ == "__main__":
    main()
