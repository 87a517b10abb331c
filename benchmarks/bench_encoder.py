"""Encoder speed and memory: training throughput, s/epoch, peak RSS, embedding throughput (JSON out).

    python benchmarks/bench_encoder.py [--chunks 5000] [--epochs 3] [--precision float32]
                                       [--threads N] [--device auto] [--paper] [--out results.json]

The chunks are the real SinD sample (data/sind/01_raw) cut into 50-step chunks and tiled to at
least ``--chunks``; 80 % train, 20 % validation, as the reference code splits. Throughput counts
train + validation chunks per second of epoch time, the reference's measure (~2.5-3 s per epoch of
507 + 127 chunks, ~200 chunks/s, 1.6 GB peak RSS on a 2-core machine). The model and the training
settings are the defaults of conf/base/parameters_train.yml (d_model 128, mask channel on, batch 64,
dropout 0); ``--paper`` takes the paper's training recipe and model options from conf/paper instead.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from ped_pipeline.encoder import EncoderConfig, TrainSettings, embed_raw_chunks, fit_encoder
from ped_pipeline.trajectories import chunk_tensor, chunk_tracks, drop_stationary, ingest_recordings

ROOT = Path(__file__).resolve().parents[1]
SIND = ROOT / "data" / "sind" / "01_raw"
REFERENCE = {"chunks_per_second": 200.0, "peak_rss_mb": 1600.0}


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def sind_chunks(n_chunks: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Every SinD sample chunk, tiled to at least ``n_chunks``; also the number of distinct ones."""
    files = sorted(SIND.resolve().rglob("Ped_smoothed_tracks.csv"))
    recordings = {str(f.parent.relative_to(SIND.resolve())): f.read_text for f in files}
    tracks, _, _ = ingest_recordings(recordings)
    tracks, _ = drop_stationary(tracks)
    chunks, _ = chunk_tracks(tracks)
    _, values, padding = chunk_tensor(chunks)
    reps = int(np.ceil(n_chunks / len(values)))
    return (
        np.tile(values, (reps, 1, 1))[:n_chunks],
        np.tile(padding, (reps, 1))[:n_chunks],
        len(values),
    )


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--chunks", type=int, default=5000)
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument("--precision", choices=["float32", "bfloat16"], default="float32")
    parser.add_argument(
        "--threads", type=int, default=None, help="torch CPU threads (default: all cores)"
    )
    parser.add_argument("--device", default="auto")
    parser.add_argument("--embed-batch", type=int, default=256)
    parser.add_argument("--paper", action="store_true", help="the paper's recipe (conf/paper)")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)

    params = yaml.safe_load((ROOT / "conf" / "base" / "parameters_train.yml").read_text())["train"]
    if args.paper:
        paper = yaml.safe_load((ROOT / "conf" / "paper" / "parameters_train.yml").read_text())
        for key, value in paper["train"].items():
            params[key] = {**params[key], **value} if isinstance(value, dict) else value
    model_config = EncoderConfig.from_params(params["model"])
    config = TrainSettings.from_params(
        {
            **params,
            "max_epochs": args.epochs,
            "progress": False,
            "precision": args.precision,
            "device": args.device,
            "num_threads": args.threads,
            "patience": 0,
        }
    )

    values, padding, distinct = sind_chunks(args.chunks)
    n_train = int(round(0.8 * len(values)))
    rss_before = peak_rss_mb()

    cpu_started = time.process_time()
    fitted = fit_encoder(
        values[:n_train],
        padding[:n_train],
        values[n_train:],
        padding[n_train:],
        {**params, **config.to_dict()},
    )
    result, norm = fitted.result, fitted.normaliser
    epoch_seconds = [h["seconds"] for h in result.history]
    train_cpu_seconds = time.process_time() - cpu_started
    rss_after_training = peak_rss_mb()

    started = time.perf_counter()
    embeddings = embed_raw_chunks(
        result.model,
        norm,
        values,
        padding,
        batch_size=args.embed_batch,
        device=args.device,
        num_threads=args.threads,
    )
    embed_seconds = time.perf_counter() - started

    median_epoch = statistics.median(epoch_seconds)
    report = {
        "benchmark": "encoder",
        "device": str(
            torch.device("cuda")
            if args.device == "auto" and torch.cuda.is_available()
            else args.device
            if args.device != "auto"
            else "cpu"
        ),
        "cpu": platform.processor() or platform.machine(),
        "cuda_device": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
        "cpu_count": os.cpu_count(),
        "torch_threads": args.threads or os.cpu_count(),
        "torch": torch.__version__,
        "precision": args.precision,
        "recipe": "paper" if args.paper else "defaults",
        "batch_size": config.batch_size,
        "model": model_config.to_dict(),
        "n_parameters": result.model.n_parameters(),
        "chunks": {
            "train": n_train,
            "validation": len(values) - n_train,
            "distinct_sind_chunks": distinct,
        },
        "epochs": args.epochs,
        "epoch_seconds": epoch_seconds,
        "seconds_per_epoch_median": median_epoch,
        # train + validation chunks per second of epoch time, the reference's measure
        "train_chunks_per_second": len(values) / median_epoch,
        "train_chunks_per_second_best_epoch": len(values) / min(epoch_seconds),
        "train_cpu_seconds_per_epoch": train_cpu_seconds / args.epochs,  # all threads together
        "load_average_1min": os.getloadavg()[0],  # > cores: a busy machine, times are inflated
        "embedding": {
            "chunks": len(values),
            "seconds": embed_seconds,
            "chunks_per_second": len(values) / embed_seconds,
            "dim": int(embeddings.shape[1]),
        },
        "peak_rss_mb": {
            "after_data": rss_before,
            "after_training": rss_after_training,
            "final": peak_rss_mb(),
        },
        "reference": REFERENCE,
    }
    report["speedup_vs_reference"] = (
        report["train_chunks_per_second"] / REFERENCE["chunks_per_second"]
    )
    report["meets_target"] = {
        "throughput_1.5x": report["speedup_vs_reference"] >= 1.5,
        "peak_rss_below_1GB": report["peak_rss_mb"]["final"] <= 1024,
    }
    text = json.dumps(report, indent=2)
    sys.stdout.write(text + "\n")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return report


if __name__ == "__main__":
    main()
