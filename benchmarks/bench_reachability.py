"""Benchmark of ``ped_pipeline.reachability.reachable_sets`` (issue #4, docs/method.md §4).

One 48-step prediction, order 50, at T = 1,000, 5,000, 15,000 and 50,000 data columns, with the
paper's options (measured input, signed-max U, 5 mm W, absolute frame: the data-driven term is real
work), with the defaults, and with the paper's options plus ``zp_reduction=10``. History = full 50-row chunks of the SinD sample's Chongqing recording
(data/sind/01_raw), drawn with replacement to reach T. Each configuration runs in a fresh
single-threaded subprocess, so its peak RSS is its own, once with the default allocator and once
with glibc's trim/mmap thresholds raised (see ALLOCATORS). Beside it, the naive propagation with
the explicit matrix zonotope (``reference_reachability.naive_reachable_sets``: CORA's product,
r·T·(q + 1) generators per step before the reduction) at the paper's options, T up to 15,000;
the per-call part for a fixed history (``cached``: ``prepare_history`` once, then
``reachable_sets_batch`` of one pedestrian per call; the absolute frame keeps the model itself),
and per pedestrian in a frame of 32 sharing that history (``batch32``); and a profile of one call
at T = 15,000 (``profile``: ms per call in each part of the core).

    python benchmarks/bench_reachability.py [--out benchmarks/results/reachability.json] [--quick]

Writes JSON to stdout and to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core

ROOT = Path(__file__).resolve().parents[1]
CSV = ROOT / "data" / "sind" / "01_raw" / "Chongqing" / "6_22_NR_1" / "Ped_smoothed_tracks.csv"
SIZES = (1_000, 5_000, 15_000, 50_000)
NAIVE_SIZES = (
    1_000,
    5_000,
    15_000,
)  # the naive product's cost grows with T·q: 50,000 takes minutes
OPTION_SETS = {
    "paper": {
        "input_definition": "measured",
        "input_set": "signed_max",
        "noise": "paper",
        "frame": "absolute",
    },
    "defaults": {},
    # Not part of the table: the sound outer approximation of Z_P (ŝ ≥ s), for its cost.
    "paper_zp10": {
        "input_definition": "measured",
        "input_set": "signed_max",
        "noise": "paper",
        "frame": "absolute",
        "zp_reduction": 10,
    },
}
# glibc returns freed heap memory to the OS above a (dynamic) trim threshold, so a small fresh
# process pays page faults for every T-sized array of every call once T ≳ 10,000 (~2 µs each in
# this VM); a process that has handled larger arrays (the pipeline) or one tuned like this does not.
ALLOCATORS = {
    "default": {},
    "tuned": {"MALLOC_TRIM_THRESHOLD_": str(256 << 20), "MALLOC_MMAP_THRESHOLD_": str(256 << 20)},
}
REFERENCE = {
    "source": "issue #4: the reference code on this kind of machine",
    "seconds": {"539": 1.2, "2205": 10.3, "3500": "22-29"},
    "memory_bytes": "16 * T**2",
    "limit": "refuses T >~ 15,000 (~306 chunks)",
}


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def chunks() -> tuple[object, object]:
    """Full 50-row chunks (x, y, vx, vy) of the Chongqing recording and one p₀ in its frame."""
    import numpy as np
    import pandas as pd

    table = pd.read_csv(CSV).sort_values(["track_id", "frame_id"])
    out = []
    for _, rows in table.groupby("track_id"):
        v = rows[["x", "y", "vx", "vy"]].to_numpy(dtype=np.float64)
        out.extend(v[i * 50 : (i + 1) * 50] for i in range(len(v) // 50))
    data = np.array(out)
    return data, data[len(data) // 2, -1, :2].copy()


def worker(
    t_target: int, option_set: str, repeats: int, min_seconds: float, method: str
) -> dict[str, object]:
    """Time one configuration in this process; report per-prediction times and peak RSS.
    ``method``: ``reachable_sets`` (the project's), ``naive`` (the explicit matrix zonotope),
    ``cached`` (the per-call part for a prepared history) or ``batch32`` (per pedestrian of 32
    sharing the prepared history, each at its own p₀)."""
    import resource
    import tracemalloc

    import numpy as np

    from ped_pipeline.reachability import ReachabilityOptions, reachable_sets
    from ped_pipeline.reachability.data_driven import prepare_history, reachable_sets_batch

    data, p0 = chunks()
    k = max(1, round(t_target / 49))
    history = data[np.random.default_rng(0).integers(0, len(data), size=k)]
    options = OPTION_SETS[option_set]
    predict, per_call = reachable_sets, 1
    if method == "naive":  # imported only here: the other workers' RSS stays their own
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from reference_reachability import naive_reachable_sets as predict
    elif method in ("cached", "batch32"):
        opts = ReachabilityOptions(**options)
        prepared = prepare_history(history, 48, opts)
        per_call = 32 if method == "batch32" else 1
        spread = np.random.default_rng(1).normal(scale=2.0, size=(per_call, 2))

        def predict(history, p0, **_):
            results = reachable_sets_batch([prepared] * per_call, p0 + spread, 48, opts)
            return results[0]

    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()
    result = predict(history, p0, **options)  # warm-up, and the allocations of one run
    traced_peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    times = []
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    begin = time.perf_counter()
    while len(times) < repeats or time.perf_counter() - begin < min_seconds:
        start = time.perf_counter()
        result = predict(history, p0, **options)
        times.append((time.perf_counter() - start) / per_call)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults
    times_ms = np.array(times) * 1e3
    if method == "naive":
        sets, result = result, reachable_sets(history, p0, **options)  # its T and diagnostics
        final_area = float(sets[-1].area())
    else:
        final_area = float(result.sets[-1].area())
    return {
        "method": method,
        "T": result.T,
        "options": option_set,
        "allocator": "tuned" if "MALLOC_TRIM_THRESHOLD_" in os.environ else "default",
        "minor_page_faults_per_call": round(faults / len(times), 1),
        "ms_median": round(float(np.median(times_ms)), 3),
        "ms_min": round(float(times_ms.min()), 3),
        "repeats": len(times),
        "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "rss_before_mib": round(rss_before / 1024, 1),
        "traced_peak_mib": round(traced_peak / 2**20, 2),
        "history_mib": round(history.nbytes / 2**20, 2),
        "final_area_m2": final_area,
        "residual_share": result.residual_share,
        "s_final": float(result.s[-1]),
    }


PROFILED = {  # the parts of one call of the core (cumulative ms per call)
    "prepare_history": "the p₀-free part: checks, transitions, input sets (absolute: the model)",
    "__init__": "the models of the batch: fit (relative frame) and sorted supports",
    "_fit_models": "Gram, pseudo-inverse, Pᵀ, residuals, W, residual share",
    "sorted_supports": "the sort of P[:, :2]ᵀ by angle and its prefix sums",
    "centre_terms": "the exact O(S·T) centre terms",
    "_propagate": "the recursion (centre terms included)",
    "generator_path": "the compiled steps: position terms and Girard reductions, 48 per call",
    "_batch": "the whole batch, results built",
}


def profile(t_target: int, option_set: str, calls: int) -> dict[str, object]:
    """ms per call spent in each part of one ``reachable_sets`` call (cProfile, cumulative)."""
    import cProfile
    import pstats

    import numpy as np

    from ped_pipeline.reachability import reachable_sets

    data, p0 = chunks()
    history = data[np.random.default_rng(0).integers(0, len(data), size=round(t_target / 49))]
    options = OPTION_SETS[option_set]
    reachable_sets(history, p0, **options)
    profiler = cProfile.Profile()
    profiler.enable()
    for _ in range(calls):
        reachable_sets(history, p0, **options)
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    parts = {}
    for (path, _, name), (_, _, _, cumulative, _) in stats.items():
        if name in PROFILED and "ped_pipeline/reachability" in path:
            parts[name] = round(1e3 * cumulative / calls, 3)
    return {"T": round(t_target / 49) * 49, "options": option_set, "ms_per_call": parts,
            "meaning": {k: PROFILED[k] for k in parts}}  # fmt: skip


EFFECTS = {
    "defaults": {},
    "input_definition=measured": {"input_definition": "measured"},
    "input_set=signed_max": {"input_set": "signed_max"},
    "noise=paper": {"noise": "paper"},
    "frame=absolute": {"frame": "absolute"},
    "noise_quantile=0.99, measured input": {"input_definition": "measured", "noise_quantile": 0.99},
    "measured input, noise=paper": {"input_definition": "measured", "noise": "paper"},
    "paper options (all four)": OPTION_SETS["paper"],
    "paper options, zp_reduction=10": OPTION_SETS["paper_zp10"],
}


def option_effects() -> dict[str, dict[str, float]]:
    """Mean/median final area and inclusion at 4.8 s on the SinD sample (Changchun + Chongqing,
    all 386 instances; history = the 30 nearest full chunks of the same recording by standardised
    chunk means, own track excluded), the protocol of tests/reachability/test_sind.py."""
    import numpy as np

    sys.path.insert(0, str(ROOT))
    from ped_pipeline.reachability import reachable_sets
    from tests.reachability.conftest import RECORDINGS, load_recording, nearest_history

    cases = []
    for path in RECORDINGS.values():
        rec = load_recording(path)
        cases += [(rec, i, nearest_history(rec, i)) for i in range(len(rec.p0))]
    out = {}
    for name, options in EFFECTS.items():
        areas, inside, share = [], [], []
        for rec, i, history in cases:
            result = reachable_sets(history, rec.p0[i], **options)
            areas.append(result.sets[-1].area())
            inside.append(bool(result.sets[-1].contains(rec.truth[i, -1])))
            share.append(result.residual_share)
        out[name] = {
            "instances": len(areas),
            "mean_final_area_m2": float(np.mean(areas)),
            "median_final_area_m2": float(np.median(areas)),
            "inclusion_4_8s": float(np.mean(inside)),
            "mean_residual_share": float(np.mean(share)),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "reachability.json"))
    parser.add_argument("--quick", action="store_true", help="fewer repeats (a smoke test)")
    parser.add_argument(
        "--effects", action="store_true", help="also measure each option's effect on SinD (~30 s)"
    )
    parser.add_argument(
        "--worker",
        nargs=5,
        metavar=("T", "OPTIONS", "REPEATS", "SECONDS", "METHOD"),
        help=argparse.SUPPRESS,
    )
    args = parser.parse_args()
    if args.worker:
        t, option_set, repeats, seconds, method = args.worker
        sys.stdout.write(
            json.dumps(worker(int(t), option_set, int(repeats), float(seconds), method)) + "\n"
        )
        return
    load_before = os.getloadavg()[0]

    def run(
        t: int, option_set: str, repeats: int, seconds: float, *, method: str, env: dict
    ) -> dict:
        proc = subprocess.run(
            [sys.executable, __file__, "--worker", str(t), option_set, str(repeats), str(seconds)]
            + [method],
            capture_output=True,
            text=True,
            check=True,
            env={**os.environ, "PYTHONPATH": str(ROOT / "src"), **env},
        )
        return json.loads(proc.stdout)

    rows = []
    for allocator, env in ALLOCATORS.items():
        for t in SIZES:
            for option_set in OPTION_SETS:
                # Each configuration repeats for at least this long: the machine may be shared.
                repeats, seconds = (5, 0.2) if args.quick else (20, 1.0)
                rows.append(run(t, option_set, repeats, seconds, method="reachable_sets", env=env))
                assert rows[-1]["allocator"] == allocator
    for t in NAIVE_SIZES[:1] if args.quick else NAIVE_SIZES:  # seconds per call: few repeats
        rows.append(run(t, "paper", 1 if args.quick else 3, 0.0, method="naive", env={}))
    for method in ("cached", "batch32"):  # the per-call part for a fixed history
        for t in NAIVE_SIZES:
            for option_set in ("paper", "defaults"):
                repeats, seconds = (3, 0.2) if args.quick else (10, 1.0)
                rows.append(run(t, option_set, repeats, seconds, method=method, env={}))
    report = {
        "benchmark": "reachable_sets, 48 steps, order 50, one core",
        "machine": {
            "python": platform.python_version(),
            "cpu": _cpu_model(),
            "cores": os.cpu_count(),
        },
        "load_average_1min": {"before": load_before, "after": os.getloadavg()[0]},
        "results": rows,
        "reference": REFERENCE,
    }
    report["profile"] = [
        profile(15_000, name, 5 if args.quick else 40) for name in ("paper", "defaults")
    ]
    if args.effects:
        report["sind_option_effects"] = option_effects()
    text = json.dumps(report, indent=2)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + "\n")
    sys.stdout.write(text + "\n")


if __name__ == "__main__":
    main()
