"""How the whole chain's time and memory grow with the data (docs/benchmarks.md, "Cost growth").

    python benchmarks/bench_growth.py [--scales 1,5,20] [--epochs 2] [--cap-s 1200]
                                      [--synthetic 2000,10000,50000,200000] [--synthetic-cap-s 900]

**The chain.** The demo is generated at each scale × its pedestrians (``demo.n_pedestrians``; its
recordings scaled alike, so that pedestrians per recording stay as in the default demo) in a fresh
project copy, then each stage runs as its own ``kedro run --pipelines=<stage>`` in a child process
of this script: data_processing, train (``--epochs`` epochs; one epoch's time is the median of
``training_history``'s per-epoch seconds), embed (train and embed at ``--threads`` torch threads), cluster, reachability (test split only, no CV:
the default). Per stage: the wall time of ``session.run`` inside the child (no interpreter start or
imports) and the child's peak resident memory (``wait4``'s ``ru_maxrss``), also less the memory it
held before the run (imports, the session). A scale has ``--cap-s`` seconds for all its stages; a
stage still running then is stopped and reported ``capped``, the stages after it ``not_reached``.

**Growth exponents.** For every stage, the slope of log(time) and log(peak memory) against
log(chunks) over the scales it finished (and between the two largest), where n log n has a slope of
about 1.1 over this range and n² of 2.

**The cluster stage's parts alone** on synthetic embeddings (Gaussian blobs of the embed stage's
width, ``train.model.d_model``) of up to 200k chunks with the cluster stage's settings
(``conf/base/parameters_cluster.yml``): HDBSCAN (``clustering.fit_hdbscan``), the Annoy index
(``clustering.build_index``) and one query per chunk, and the leave-one-out threshold distances
(``clustering.leave_one_out_distances``), each size in a child process with ``--synthetic-cap-s``;
a part that hits the cap is not tried at the larger sizes.

JSON to benchmarks/results/bench_growth.json (and stdout), with the load average.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_default_run import copy_project  # noqa: E402 (one project copy for every benchmark)

STAGES = ("data_processing", "train", "embed", "cluster", "reachability")
DEFAULT_PEDESTRIANS = 220  # conf/base/parameters_demo_data.yml
DEFAULT_RECORDINGS = 4
SYNTHETIC_PARTS = ("hdbscan", "annoy", "leave_one_out")


def say(message: str) -> None:
    """Progress on stderr (stdout ends with the JSON)."""
    print(message, file=sys.stderr, flush=True)  # noqa: T201


def peak_mb(rusage) -> float:
    return rusage.ru_maxrss / 1024.0  # Linux: kilobytes


def run_child(command: list[str], env: dict, cwd: Path, timeout_s: float) -> dict:
    """Run ``command`` in its own process group; its last stdout line is a JSON object. On
    timeout the group is killed: ``{"status": "capped"}``."""
    start = time.perf_counter()
    process = subprocess.Popen(
        command,
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        stdout, stderr = process.communicate(timeout=max(1.0, timeout_s))
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        return {"status": "capped", "process_wall_s": round(time.perf_counter() - start, 1)}
    wall = time.perf_counter() - start
    lines = [line for line in stdout.strip().splitlines() if line.startswith("{")]
    if process.returncode != 0 or not lines:
        return {
            "status": "failed",
            "returncode": process.returncode,
            "process_wall_s": round(wall, 1),
            "tail": (stdout + stderr)[-3000:],
        }
    return {"status": "ok", "process_wall_s": round(wall, 1), **json.loads(lines[-1])}


def own_peak_mb() -> float:
    """This process's peak resident memory, or its largest worker's (the reachability stage's
    process pool), whichever is larger."""
    import resource

    return max(
        peak_mb(resource.getrusage(resource.RUSAGE_SELF)),
        peak_mb(resource.getrusage(resource.RUSAGE_CHILDREN)),
    )


def rss_mb() -> float:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


# ---------------------------------------------------------------------------- child: one stage
def stage_child(project: Path, stage: str, params: str) -> None:
    """``kedro run --pipelines=<stage> --params=<params>`` in this process, timed around the run."""
    from kedro.framework.session import KedroSession
    from kedro.framework.startup import bootstrap_project
    from omegaconf import OmegaConf

    bootstrap_project(project)
    runtime = OmegaConf.to_container(OmegaConf.from_dotlist(params.split(","))) if params else {}
    with KedroSession.create(project_path=project, runtime_params=runtime) as session:
        before = rss_mb()
        start = time.perf_counter()
        session.run(pipeline_names=[stage])
        run_s = time.perf_counter() - start
    print(  # noqa: T201 (the parent reads this line)
        json.dumps(
            {"run_s": round(run_s, 2), "rss_before_mb": round(before, 1), "peak_mb": own_peak_mb()}
        )
    )


# ---------------------------------------------------------------------------- child: synthetic
def synthetic_child(part: str, n: int, dimension: int) -> None:
    """One part of the cluster stage on ``n`` synthetic embeddings (20 Gaussian blobs, 10 % noise)."""
    import yaml

    from ped_pipeline.clustering import ClusterSettings
    from ped_pipeline.clustering.fit import NOISE, fit_hdbscan
    from ped_pipeline.clustering.index import build_index, leave_one_out_distances

    settings = ClusterSettings.from_params(
        yaml.safe_load((ROOT / "conf/base/parameters_cluster.yml").read_text())["cluster"]
    )
    rng = np.random.default_rng(0)
    centres = rng.normal(0.0, 3.0, (20, dimension))
    vectors = centres[rng.integers(0, 20, n)] + rng.normal(0.0, 0.5, (n, dimension))
    noise = rng.random(n) < 0.1
    vectors[noise] = rng.normal(0.0, 4.0, (int(noise.sum()), dimension))
    labels = np.where(noise, NOISE, 0)  # the index and the threshold: the blobs are the clusters
    before = rss_mb()
    start = time.perf_counter()
    if part == "hdbscan":
        found = fit_hdbscan(vectors, settings.hdbscan)
        extra = {"clusters": int(found.max() + 1), "noise_share": float((found == NOISE).mean())}
    elif part == "annoy":
        annoy = settings.annoy
        index = build_index(
            np.arange(n).astype(str),
            vectors,
            labels,
            n_trees=annoy.n_trees,
            search_k=annoy.search_k,
            metric=annoy.metric,
            seed=settings.seed,
            n_jobs=annoy.n_jobs,
        )
        built = time.perf_counter() - start
        queries = vectors[rng.integers(0, n, min(n, 2000))]
        query_start = time.perf_counter()
        index.assign(queries)
        per_query = (time.perf_counter() - query_start) / len(queries)
        extra = {"build_s": round(built, 2), "query_ms": round(per_query * 1e3, 3)}
    else:
        leave_one_out_distances(
            vectors, labels != NOISE, "euclidean", settings.annoy.block_elements
        )
        extra = {}
    seconds = time.perf_counter() - start
    print(  # noqa: T201 (the parent reads this line)
        json.dumps(
            {
                "run_s": round(seconds, 2),
                "rss_before_mb": round(before, 1),
                "peak_mb": own_peak_mb(),
                **extra,
            }
        )
    )


# ---------------------------------------------------------------------------- parent
def slope(xs: list[float], ys: list[float]) -> float | None:
    """Least-squares slope of log y against log x (None with fewer than two points)."""
    points = [(math.log(x), math.log(y)) for x, y in zip(xs, ys, strict=True) if x > 0 and y > 0]
    if len(points) < 2:
        return None
    x, y = np.array(points).T
    return round(float(np.polyfit(x, y, 1)[0]), 2)


def chunk_count(project: Path) -> int | None:
    import pandas as pd

    path = project / "data/05_model_input/chunks.parquet"
    if not path.is_file():
        return None
    return int(pd.read_parquet(path, columns=["chunk_id"])["chunk_id"].nunique())


def epoch_seconds(project: Path) -> float | None:
    path = project / "data/08_reporting/training_history.json"
    if not path.is_file():
        return None
    history = json.loads(path.read_text())
    seconds = [epoch["seconds"] for epoch in history["epochs"]]
    return round(float(np.median(seconds)), 2) if seconds else None


def run_scale(scale: int, epochs: int, cap_s: float, env: dict, threads: int) -> dict:
    project = Path(tempfile.mkdtemp(prefix=f"ped_pipeline_growth_{scale}x_"))
    copy_project(project)
    pedestrians = DEFAULT_PEDESTRIANS * scale
    params = (
        f"demo.n_pedestrians={pedestrians},demo.n_recordings={DEFAULT_RECORDINGS * scale},"
        f"train.max_epochs={epochs},train.progress=false,reachability.progress=false,"
        f"train.num_threads={threads},embed.num_threads={threads}"
    )
    child_env = {**env, "MLFLOW_TRACKING_URI": f"sqlite:///{project / 'mlflow.db'}"}
    out: dict = {"scale": scale, "pedestrians": pedestrians, "params": params, "stages": {}}
    deadline = time.perf_counter() + cap_s
    for stage in ("demo_data", *STAGES):
        left = deadline - time.perf_counter()
        if left <= 0:
            out["stages"][stage] = {"status": "not_reached"}
            continue
        command = [sys.executable, __file__, "--stage", stage, "--project", str(project)]
        result = run_child([*command, "--params", params], child_env, project, left)
        if "peak_mb" in result:
            result["peak_mb"] = round(result["peak_mb"], 1)
            result["peak_over_start_mb"] = round(result["peak_mb"] - result["rss_before_mb"], 1)
        out["stages"][stage] = result
        say(f"{scale}x {stage}: {result.get('status')} {result.get('run_s')} s")
        if result["status"] != "ok":
            deadline = 0.0  # the later stages need this one's outputs
        if stage == "data_processing":
            out["chunks"] = chunk_count(project)
    out["epoch_s"] = epoch_seconds(project)
    out["capped"] = any(s.get("status") == "capped" for s in out["stages"].values())
    shutil.rmtree(project, ignore_errors=True)
    return out


def growth(scales: list[dict]) -> dict:
    """Per stage: exponents of time and of the memory a stage adds (peak less the memory before
    its run) in the chunks (all finished scales; the two largest)."""
    out = {}
    for stage in (*STAGES, "epoch"):
        rows = [
            (
                s["chunks"],
                s["epoch_s"] if stage == "epoch" else s["stages"][stage].get("run_s"),
                None if stage == "epoch" else s["stages"][stage].get("peak_over_start_mb"),
            )
            for s in scales
            if s.get("chunks")
            and (s["epoch_s"] if stage == "epoch" else s["stages"][stage].get("status") == "ok")
        ]
        if not rows:
            continue
        chunks, seconds, memory = zip(*rows, strict=True)
        out[stage] = {
            "time_exponent": slope(list(chunks), list(seconds)),
            "time_exponent_largest_two": slope(list(chunks[-2:]), list(seconds[-2:])),
            "memory_exponent": None if stage == "epoch" else slope(list(chunks), list(memory)),
        }
    return out


def run_synthetic(sizes: list[int], cap_s: float, env: dict, dimension: int) -> list[dict]:
    rows, stopped = [], set()
    for n in sizes:
        for part in SYNTHETIC_PARTS:
            if part in stopped:
                rows.append({"part": part, "n": n, "status": "not_tried (a smaller size capped)"})
                continue
            command = [sys.executable, __file__, "--synthetic-part", part, "--n", str(n)]
            result = run_child([*command, "--dimension", str(dimension)], env, ROOT, cap_s)
            if result["status"] != "ok":
                stopped.add(part)
            if "peak_mb" in result:
                result["peak_mb"] = round(result["peak_mb"], 1)
            rows.append({"part": part, "n": n, **result})
            say(f"synthetic {part} n={n}: {result.get('status')} {result.get('run_s')} s")
    return rows


def synthetic_growth(rows: list[dict]) -> dict:
    out = {}
    for part in SYNTHETIC_PARTS:
        done = [r for r in rows if r["part"] == part and r.get("status") == "ok"]
        xs = [r["n"] for r in done]
        out[part] = {
            "time_exponent": slope(xs, [r["run_s"] for r in done]),
            "time_exponent_largest_two": slope(xs[-2:], [r["run_s"] for r in done[-2:]]),
        }
    return out


def figure(report: dict, path: Path) -> None:
    """Log–log time against chunks: each stage of the chain and each synthetic part, with n and
    n² guides; a run stopped by the cap is drawn as a lower bound (▲ at the time it had run)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ped_pipeline.plotting import log_axis_plain_labels

    def lines(axes, series: dict[str, list[tuple[int, dict]]]) -> None:
        for i, (label, rows) in enumerate(series.items()):
            done = [(n, r["run_s"]) for n, r in rows if r.get("status") == "ok"]
            capped = [(n, r["process_wall_s"]) for n, r in rows if r.get("status") == "capped"]
            if done:
                axes.plot(*zip(*done, strict=True), "o-", color=f"C{i}", label=label)
            if capped:
                axes.plot(*zip(*capped, strict=True), "^", color=f"C{i}", mfc="none", ms=9)
                if done:
                    axes.plot(
                        [done[-1][0], capped[0][0]], [done[-1][1], capped[0][1]], ":", color=f"C{i}"
                    )

    fig, (chain, parts) = plt.subplots(1, 2, figsize=(11, 4.4))
    scales = [s for s in report["scales"] if s.get("chunks")]
    series = {stage: [(s["chunks"], s["stages"][stage]) for s in scales] for stage in STAGES}
    series["one training epoch"] = [
        (s["chunks"], {"status": "ok", "run_s": s["epoch_s"]}) for s in scales if s.get("epoch_s")
    ]
    lines(chain, series)
    lines(
        parts,
        {
            part: [(r["n"], r) for r in report["synthetic"] if r["part"] == part]
            for part in SYNTHETIC_PARTS
        },
    )
    titles = (
        "the chain, per stage (demo 1×, 5×, 20×)",
        "the cluster stage's parts, synthetic embeddings",
    )
    for axes, title in zip((chain, parts), titles, strict=True):
        axes.set_xscale("log")
        axes.set_yscale("log")
        lo, hi = axes.get_xlim()
        ylo, _ = axes.get_ylim()
        guide = np.geomspace(lo, hi, 10)
        for power, style in ((1, ":"), (2, "--")):
            label = f"∝ n{'²' if power == 2 else ''}"
            axes.plot(guide, ylo * 2 * (guide / lo) ** power, "k" + style, lw=0.8, label=label)
        log_axis_plain_labels(axes.xaxis)
        axes.set_xlabel("chunks")
        axes.set_ylabel("seconds")
        axes.set_title(title + " (▲: stopped by the cap)", fontsize=9)
        axes.legend(fontsize=7)
        axes.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scales", default="1,5,20", help="× the demo's pedestrians")
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--cap-s", type=float, default=1200.0, help="seconds per scale")
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads of train and embed (on a shared machine one is faster than two)",
    )
    parser.add_argument("--synthetic", default="2000,10000,50000,200000", help="chunk counts")
    parser.add_argument("--synthetic-cap-s", type=float, default=900.0)
    parser.add_argument("--dimension", type=int, default=128, help="train.model.d_model")
    parser.add_argument(
        "--output", type=Path, default=ROOT / "benchmarks/results/bench_growth.json"
    )
    parser.add_argument("--figure", type=Path, default=ROOT / "docs/figures/growth.png")
    parser.add_argument(
        "--replot",
        action="store_true",
        help="only recompute the exponents and redraw the figure from --output",
    )
    parser.add_argument(
        "--synthetic-from",
        type=Path,
        default=None,
        help="with --replot: take the synthetic rows from this JSON (a run with --scales '')",
    )
    # the children
    parser.add_argument("--stage", help=argparse.SUPPRESS)
    parser.add_argument("--project", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--params", default="", help=argparse.SUPPRESS)
    parser.add_argument("--synthetic-part", choices=SYNTHETIC_PARTS, help=argparse.SUPPRESS)
    parser.add_argument("--n", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.stage:
        stage_child(args.project, args.stage, args.params)
        return 0
    if args.synthetic_part:
        synthetic_child(args.synthetic_part, args.n, args.dimension)
        return 0
    if args.replot:
        report = json.loads(args.output.read_text())
        if args.synthetic_from is not None:
            other = json.loads(args.synthetic_from.read_text())
            report["synthetic"] = other["synthetic"]
            report["synthetic_growth"] = synthetic_growth(other["synthetic"])
            report["synthetic_run"] = {
                k: other.get(k) for k in ("when", "load_average_start", "load_average_end")
            }
        report["growth"] = growth(report["scales"])
        args.output.write_text(json.dumps(report, indent=2) + "\n")
        figure(report, args.figure)
        return 0

    env = {
        **os.environ,
        "KEDRO_DISABLE_TELEMETRY": "1",
        "MLFLOW_DISABLE_TELEMETRY": "true",
        "PYTHONPATH": os.pathsep.join(
            [str(ROOT / "src"), *filter(None, [os.environ.get("PYTHONPATH")])]
        ),
    }
    report: dict = {
        "benchmark": "cost growth of the whole chain (demo at several sizes) and of the cluster "
        "stage's parts on synthetic embeddings",
        "epochs": args.epochs,
        "torch_threads": args.threads,
        "cap_s_per_scale": args.cap_s,
        "synthetic_cap_s": args.synthetic_cap_s,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "when": datetime.now(UTC).isoformat(timespec="seconds"),
        "load_average_start": os.getloadavg(),
        "scales": [],
        "growth": {},
        "synthetic": [],
    }

    def write() -> None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps(report, indent=2) + "\n")

    for scale in (int(s) for s in args.scales.split(",") if s):
        report["scales"].append(run_scale(scale, args.epochs, args.cap_s, env, args.threads))
        report["growth"] = growth(report["scales"])
        write()
    sizes = [int(n) for n in args.synthetic.split(",") if n]
    report["synthetic"] = run_synthetic(sizes, args.synthetic_cap_s, env, args.dimension)
    report["synthetic_growth"] = synthetic_growth(report["synthetic"])
    report["load_average_end"] = os.getloadavg()
    write()
    figure(report, args.figure)
    print(json.dumps({k: report[k] for k in ("growth", "synthetic_growth")}, indent=2))  # noqa: T201
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
