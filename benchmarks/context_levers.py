"""Every method side by side on the protocols of docs/calibration.md, as area ÷ the calibrated box's
with 90 % intervals at the final step (JSON and a Markdown table out).

    python benchmarks/context_levers.py [--protocols sind_test,sind_loio,ethucy]
        [--methods baseline,raw_clusters,...] [--set train.max_epochs=5 --set ...]
        [--ethucy-dir FOLDER] [--cores 2] [--output benchmarks/results/context_levers.json]

Each protocol is one ``kedro run`` in a fresh project copy (``bench_default_run.copy_project``,
the SinD sample linked in, a throw-away MLflow store), with the methods given (default: the
environment's ``reachability.methods``) and any ``--set key=value`` (dotted keys; values read as
YAML) passed through a run config file, so lists work:

* ``sind_test``: ``--env=sind``: chosen on the train + validation tracks, reported on the test
  tracks (split conformal, λ from the validation tracks); its predictor stage names the default
  method by the project's rule on the train + validation tracks (``default_method.csv``);
* ``sind_loio``: ``--env=sind``, ``reachability.cv_folds`` with ``cv_by: intersection``: each
  intersection's tracks predicted and calibrated from the other intersections' (cross-conformal);
* ``sind_cv``: ``--env=sind``, 10 folds by track (every track scored once; the settings were
  chosen on some of them: marked so);
* ``ethucy``: ``--env=ethucy`` on the ETH/UCY files in ``--ethucy-dir`` (leave-one-scene-out).

Read from each run's ``08_reporting/calibration_summary.csv``: per method and level, at the last
step, the mean calibrated area ÷ the calibrated box's (``area_ratio_to_physics``) with its 90 %
interval, the coverage with its interval and n.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_default_run import ROOT, copy_project, pin_to, run_environment  # noqa: E402

PROTOCOLS = {
    "sind_test": {
        "env": "sind",
        "pipelines": "data_processing,train,embed,cluster,reachability,predictor",
        "params": {},
        "note": "chosen on train + validation tracks, reported on the test tracks",
    },
    "sind_loio": {
        "env": "sind",
        "pipelines": "data_processing,train,embed,cluster,reachability",
        "params": {"reachability": {"cv_folds": 10, "cv_by": "intersection"}},
        "note": "each intersection from the others (settings chosen on SinD train + validation)",
    },
    "sind_cv": {
        "env": "sind",
        "pipelines": "data_processing,train,embed,cluster,reachability",
        "params": {"reachability": {"cv_folds": 10}},
        "note": "10 folds by track: settings chosen on some of these tracks",
    },
    "ethucy": {
        "env": "ethucy",
        "pipelines": "data_processing,train,embed,cluster,reachability",
        "params": {},
        "note": "leave-one-scene-out, settings chosen on SinD",
    },
}
COLUMNS = (
    "method",
    "level",
    "n",
    "tracks",
    "coverage",
    "coverage_low",
    "coverage_high",
    "mean_area",
    "area_ratio_to_physics",
    "area_ratio_low",
    "area_ratio_high",
)


def merged(base: dict, extra: dict) -> dict:
    """``base`` with ``extra`` merged into it, nested mappings key by key."""
    out = dict(base)
    for key, value in extra.items():
        out[key] = merged(out.get(key, {}), value) if isinstance(value, dict) else value
    return out


def dotted(assignments: list[str]) -> dict:
    """``["a.b=1", "c=[x, y]"]`` → ``{"a": {"b": 1}, "c": ["x", "y"]}`` (values read as YAML)."""
    out: dict = {}
    for text in assignments:
        key, sep, value = text.partition("=")
        if not sep:
            raise SystemExit(f"--set {text!r}: expected key=value")
        nested: dict = {}
        node = nested
        *parents, leaf = key.strip().split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = yaml.safe_load(value)
        out = merged(out, nested)
    return out


def run_protocol(name: str, params: dict, args: argparse.Namespace) -> dict:
    """One protocol's run in a fresh project copy; its final-step table and the run's facts."""
    spec = PROTOCOLS[name]
    project = Path(tempfile.mkdtemp(prefix=f"ped_pipeline_{name}_"))
    copy_project(project)
    sind = project / "data" / "sind"
    sind.mkdir(parents=True, exist_ok=True)
    (sind / "01_raw").symlink_to(ROOT / "data" / "sind" / "01_raw")
    params = merged(spec["params"], params)
    if spec["env"] == "ethucy":
        if args.ethucy_dir is None:
            raise SystemExit("the ethucy protocol needs --ethucy-dir (the eight .txt files)")
        params = merged(params, {"raw_dir": str(Path(args.ethucy_dir).resolve())})
    config = project / "levers_run.yml"
    run = {"env": spec["env"], "pipelines": spec["pipelines"], "params": params}
    config.write_text(yaml.safe_dump({"run": run}))
    env = run_environment(project, args.cores)
    start = time.perf_counter()
    result = subprocess.run(
        [sys.executable, "-m", "kedro", "run", f"--config={config}"],
        cwd=project,
        env=env,
        capture_output=True,
        text=True,
        preexec_fn=pin_to(args.cores),
        check=False,
    )
    wall = time.perf_counter() - start
    facts = {"protocol": name, "note": spec["note"], "run": run, "wall_s": round(wall, 1)}
    facts["returncode"] = result.returncode
    if result.returncode != 0:
        facts["error"] = result.stderr[-3000:]
        return facts
    reporting = project / "data" / spec["env"] / "08_reporting"
    summary = pd.read_csv(reporting / "calibration_summary.csv")
    last = summary[summary["step"] == summary["step"].max()]
    facts["final_step"] = int(summary["step"].max())
    facts["rows"] = json.loads(last[list(COLUMNS)].to_json(orient="records"))
    default = reporting / "default_method.csv"
    if default.is_file():
        facts["default_method_table"] = json.loads(pd.read_csv(default).to_json(orient="records"))
    if args.keep:
        facts["project"] = str(project)
    return facts


def interval(value: float, low: float, high: float, digits: int = 2) -> str:
    if pd.isna(value):
        return "—"
    if pd.isna(low) or pd.isna(high):
        return f"{value:.{digits}f}"
    return f"{value:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def markdown(report: list[dict]) -> str:
    """One table per protocol: method × level, ratio to the box and coverage with intervals."""
    lines = []
    for facts in report:
        lines.append(f"\n**{facts['protocol']}** ({facts['note']}; {facts['wall_s']:.0f} s)\n")
        if "rows" not in facts:
            lines.append(f"run failed (exit {facts['returncode']})\n")
            continue
        lines.append("| method | level | n | ratio to the box [90 %] | coverage % [90 %] |")
        lines.append("|---|---|---|---|---|")
        for r in facts["rows"]:
            cover = interval(
                100 * r["coverage"],
                100 * (r["coverage_low"] if r["coverage_low"] is not None else float("nan")),
                100 * (r["coverage_high"] if r["coverage_high"] is not None else float("nan")),
                1,
            )
            ratio = interval(
                *(
                    float("nan") if r[c] is None else r[c]
                    for c in ("area_ratio_to_physics", "area_ratio_low", "area_ratio_high")
                )
            )
            lines.append(f"| {r['method']} | {r['level']:g} | {r['n']} | {ratio} | {cover} |")
        chosen = [r for r in facts.get("default_method_table", []) if r.get("default")]
        for r in chosen:  # the predictor stage's rule, on the train + validation tracks
            lines.append(
                f"\ndefault method (inner CV on the train + validation tracks, n = {r['n']}): "
                f"**{r['method']}**, "
                f"{interval(r['ratio_to_box'], r['ratio_low'], r['ratio_high'])} × the box at "
                f"{r['level']:g} there"
            )
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--protocols", default="sind_test,sind_loio", help=", ".join(PROTOCOLS))
    parser.add_argument("--methods", default="", help="reachability.methods (comma-separated)")
    parser.add_argument("--set", action="append", default=[], help="key=value (dotted, YAML)")
    parser.add_argument("--ethucy-dir", default=None, help="folder of the ETH/UCY .txt files")
    parser.add_argument("--cores", type=int, default=2, help="CPUs each run may use")
    parser.add_argument("--keep", action="store_true", help="keep the project copies")
    parser.add_argument(
        "--output", type=Path, default=ROOT / "benchmarks/results/context_levers.json"
    )
    args = parser.parse_args()
    names = [p.strip() for p in args.protocols.split(",") if p.strip()]
    unknown = sorted(set(names) - set(PROTOCOLS))
    if unknown:
        raise SystemExit(f"unknown protocol(s) {unknown}; choose from {', '.join(PROTOCOLS)}")
    params = dotted(args.set)
    if args.methods:
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        params = merged(params, {"reachability": {"methods": methods}})
    report = [run_protocol(name, params, args) for name in names]
    out = {
        "benchmark": "every method's calibrated area ÷ the calibrated box's, per protocol",
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "cores": args.cores,
        "load_average": os.getloadavg(),
        "protocols": report,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(out, indent=1))
    text = markdown(report)
    args.output.with_suffix(".md").write_text(text)
    print(text)  # noqa: T201 (the table is the output)
    return 0 if all(f["returncode"] == 0 for f in report) else 1


if __name__ == "__main__":
    raise SystemExit(main())
