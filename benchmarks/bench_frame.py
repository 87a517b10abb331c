"""A frame in one call: p50/p95 per frame of 1, 8, 32 and 64 pedestrians, in-process and over
HTTP, and a bounded load test of the served model (JSON out; docs/benchmarks.md).

    python benchmarks/bench_frame.py [--repeats 200] [--http-repeats 200] [--load-seconds 60]
                                     [--plain-process] [--out benchmarks/results/bench_frame.json]

Builds its own small model as ``bench_predict.py`` does (a fresh project copy, ``kedro run
--env=sind`` on the SinD sample, 2 epochs, a throw-away sqlite MLflow store). The sample never has
more than about 5 pedestrians visible at once, so each frame is drawn from a pool of observed
windows taken at different times and recordings of the sample (each window a track's rows up to
a time, its real past: 60 rows, the last 50 observed); pedestrians are unique within a frame. On
one core (torch and BLAS threads 1):

* in-process: ``Predictor.predict_frame`` of frames of 1, 8, 32, 64 pedestrians, at least
  ``--repeats`` frames each, with the run's default method (its ``default_method.json``) and
  ``transformer_clusters`` (one method per
  pedestrian), with the run's history and with the history replicated (``bench_predict``'s
  ``replicated``: mean T ≈ ``--target-columns``); wall clock and the process's CPU time; the
  process settled after the load as the served model's is (``settle_for_serving``: heap
  frozen, freed memory kept; ``--plain-process``: not);
* over HTTP: ``mlflow models serve`` (1 worker) on loopback, a frame of 32 as one request
  (``frame: true``), ``--http-repeats`` requests with the full answer and as many with
  ``answer: compact`` (the sets without their vertices);
* a load test: 4 client threads send frames of 32 (compact answers) for ``--load-seconds`` s
  and then stop;
  requests served and failed, their p50/p95, the server's resident memory at start and end.

Targets (issue 23): a frame of 32 ≤ 100 ms p95 on one core, one pedestrian ≤ 5 ms p95 (wall on a
quiet machine and CPU time), a frame of 32 over HTTP ≤ 200 ms p95, 0 failed requests.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

for _name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
os.environ.setdefault("KEDRO_DISABLE_TELEMETRY", "1")
os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_predict import (  # noqa: E402
    build_run,
    on_one_core_in_temp_folder,
    percentiles,
    replicated,
    rss_mb,
    serve,
)

ROOT = Path(__file__).resolve().parents[1]
SIZES = (1, 8, 32, 64)
WINDOW = 60  # rows of real past per pedestrian (the last 50 are its observed window)
WINDOW_STEP = 20  # windows of a track start this many rows apart (different times)
COLUMNS = ["pedestrian", "intersection", "t", "x", "y", "vx", "vy", "ax", "ay"]
HTTP_FRAME = 32
CLIENTS = 4


def window_pool(tracks: pd.DataFrame) -> list[pd.DataFrame]:
    """Every window of every track of the sample: WINDOW rows ending at a time, its real past."""
    pool = []
    for track_id, track in tracks.sort_values(["track_id", "t"]).groupby("track_id"):
        for end in range(WINDOW, len(track) + 1, WINDOW_STEP):
            rows = track.iloc[end - WINDOW : end]
            pool.append(rows.assign(pedestrian=f"{track_id}@{end}")[COLUMNS])
    return pool


def frames(pool: list[pd.DataFrame], size: int, count: int, seed: int) -> list[pd.DataFrame]:
    """``count`` frames of ``size`` windows drawn from the pool (different per frame)."""
    rng = np.random.default_rng(seed)
    return [
        pd.concat([pool[i] for i in rng.choice(len(pool), size=size, replace=False)])
        for _ in range(count)
    ]


def time_frames(call, batch: list[pd.DataFrame]) -> tuple[list[float], list[float]]:
    """ms per frame of ``call(frame)``: (wall clock, this process's CPU time)."""
    call(batch[0])  # warm-up (first embedding, caches)
    wall, cpu = [], []
    for frame in batch:
        start, start_cpu = time.perf_counter(), time.process_time()
        call(frame)
        wall.append(1000 * (time.perf_counter() - start))
        cpu.append(1000 * (time.process_time() - start_cpu))
    return wall, cpu


def request_body(frame: pd.DataFrame, answer: str = "full") -> bytes:
    table = frame.assign(frame=True, answer=answer)
    return json.dumps({"dataframe_split": table.to_dict(orient="split", index=False)}).encode()


def post(url: str, body: bytes, timeout: float = 120) -> int:
    """POST one request; the answer's size in bytes."""
    request = urllib.request.Request(url, body, {"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=timeout) as response:
        return len(response.read())


def load_test(url: str, bodies: list[bytes], seconds: float, server_pid: int) -> dict:
    """CLIENTS threads send frames for ``seconds`` s, then stop: served, failed, latencies."""
    stop = time.monotonic() + seconds
    served, failed, latencies, errors = [], [], [], []
    lock = threading.Lock()

    def client(k: int) -> None:
        i = k
        while time.monotonic() < stop:
            start = time.perf_counter()
            try:
                post(url, bodies[i % len(bodies)], timeout=60)
            except (OSError, urllib.error.URLError) as error:
                with lock:
                    failed.append(1)
                    errors.append(repr(error)[:200])
            else:
                with lock:
                    served.append(1)
                    latencies.append(1000 * (time.perf_counter() - start))
            i += CLIENTS

    rss_start = rss_mb(server_pid)
    threads = [threading.Thread(target=client, args=(k,)) for k in range(CLIENTS)]
    began = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    elapsed = time.perf_counter() - began
    out = {
        "clients": CLIENTS,
        "frame_pedestrians": HTTP_FRAME,
        "seconds": round(elapsed, 1),
        "served": len(served),
        "failed": len(failed),
        "pedestrians_per_s": round(len(served) * HTTP_FRAME / elapsed, 1),
        "server_rss_mb_start": round(rss_start, 1),
        "server_rss_mb_end": round(rss_mb(server_pid), 1),
        "first_errors": errors[:3],
    }
    if latencies:
        out.update({k: round(v, 1) for k, v in percentiles(latencies).items()})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=200, help="frames per size (≥ 200)")
    parser.add_argument("--http-repeats", type=int, default=200)
    parser.add_argument("--load-seconds", type=float, default=60.0)
    parser.add_argument("--target-columns", type=int, default=15000)
    parser.add_argument(
        "--plain-process",
        action="store_true",
        help="time in-process frames without settle_for_serving (the served model settles)",
    )
    parser.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "bench_frame.json"
    )
    on_one_core_in_temp_folder(run, parser.parse_args(), "bench_frame_")


def run(args: argparse.Namespace, work: Path) -> None:
    """The whole benchmark in the temp folder ``work``."""
    import signal

    os.environ["MLFLOW_TRACKING_URI"] = f"sqlite:///{work / 'mlflow.db'}"
    started = time.perf_counter()
    project, run_id = build_run(work)
    build_s = time.perf_counter() - started

    from ped_pipeline.predict.predictor import Predictor

    data = project / "data" / "sind"
    predictor = Predictor.from_folder(data / "07_model_output" / "predictor")
    pool = window_pool(pd.read_parquet(data / "03_primary" / "tracks.parquet"))
    # the run's own default (its inner-CV choice, default_method.json) and transformer_clusters
    methods = list(dict.fromkeys([predictor.default_method, "transformer_clusters"]))
    result: dict = {
        "cpu_threads": 1,
        "build_run_s": round(build_s, 1),
        "windows_in_pool": len(pool),
        "frames_per_size": args.repeats,
        "default_method": predictor.default_method,
        "load_average_at_start": round(os.getloadavg()[0], 2),
    }
    sample = frames(pool, 32, 5, seed=0)
    answers = [a for f in sample for a in predictor.predict_frame(f, methods=[methods[-1]])]
    mean_t = float(np.mean([a.T for a in answers if a.T])) if any(a.T for a in answers) else 0.0
    copies = max(1, round(args.target_columns / mean_t)) if mean_t else 1
    result["history_copies"] = copies
    histories = {"default": predictor, "replicated": replicated(predictor, copies)}
    if not args.plain_process:  # as the served model and the replay do after their load
        from ped_pipeline.predict.process import settle_for_serving

        result["settled_for_serving"] = settle_for_serving()
    for label, model in histories.items():
        used = [a for f in sample for a in model.predict_frame(f, methods=[methods[-1]])]
        result[f"{label}_history_mean_T"] = round(float(np.mean([a.T for a in used])), 1)
        for method in methods:
            for size in SIZES:
                batch = frames(pool, size, args.repeats, seed=size)
                wall, cpu = time_frames(
                    lambda f, m=model, name=method: m.predict_frame(f, methods=[name]), batch
                )
                name = f"inprocess_{label}_{method}_frame{size}"
                for key, value in percentiles(wall).items():
                    result[f"{name}_{key}"] = round(value, 2)
                for key, value in percentiles(cpu).items():
                    result[f"{name}_cpu_{key}"] = round(value, 2)
        result[f"{label}_cache"] = {
            "hits": model._history_cache.hits,
            "misses": model._history_cache.misses,
            "mb": round(model._history_cache.bytes / 2**20, 1),
        }
    result["load_average_after_inprocess"] = round(os.getloadavg()[0], 2)

    server, url = serve(project, run_id, work / "server.log")
    try:
        http_frames = frames(pool, HTTP_FRAME, args.http_repeats, seed=7)
        for answer in ("full", "compact"):  # compact: the sets without their vertices
            bodies = [request_body(f, answer) for f in http_frames]
            answer_bytes = post(url, bodies[0])  # warm-up
            wall = []
            for body in bodies:
                start = time.perf_counter()
                post(url, body)
                wall.append(1000 * (time.perf_counter() - start))
            for key, value in percentiles(wall).items():
                result[f"http_{answer}_frame{HTTP_FRAME}_{key}"] = round(value, 1)
            result[f"http_{answer}_answer_mb"] = round(answer_bytes / 2**20, 2)
        result["http_request_mb"] = round(len(bodies[0]) / 2**20, 2)
        result["load_test"] = load_test(url, bodies, args.load_seconds, server.pid)
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)
    result["load_average_at_end"] = round(os.getloadavg()[0], 2)
    result["total_s"] = round(time.perf_counter() - started, 1)
    text = json.dumps(result, indent=1)
    print(text)  # noqa: T201
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)


if __name__ == "__main__":
    main()
