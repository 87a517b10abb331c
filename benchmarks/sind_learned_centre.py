"""The learned centre's settings on the SinD sample (docs/calibration.md, "Learned centre").

    python benchmarks/sind_learned_centre.py [--data data/sind]

Reads a finished ``kedro run --env=sind``'s ``05_model_input`` (chunks, track_split,
reachability_instances). Two measurements:

* **alpha** (how the default was chosen): the forecast fitted on the train tracks' history bank,
  ADE / FDE on the validation tracks' instances of Changchun and Chongqing (never the test
  tracks') for each ridge penalty, beside constant velocity (measured v₀, and causal over 8 rows);
* **context and embedding features** (``--context``): the same fit with the ``chunk_context``
  columns (on a crosswalk, distance left on it, standing, time standing, region) and / or the
  first 16 components of the encoder embedding (``07_model_output/embeddings``) added to the
  features, on the same validation instances;
* **variants under 10-fold CV by track** (``reachability.cv_folds: 10``; *settings chosen on these
  tracks* if any is picked from it): ``learned_centre`` and ``physics`` only, cross-conformal at
  4.8 s, the calibrated mean area ÷ the box's at 90 / 95 / 99 % (200 resamples) and the ADE.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from ped_pipeline.evaluation.bootstrap import calibration_summary
from ped_pipeline.evaluation.calibration import gauge_table
from ped_pipeline.forecast import LearnedCentreSettings
from ped_pipeline.reachability import ReachabilityOptions
from ped_pipeline.selection.engine import run_methods
from ped_pipeline.selection.history import HistoryBank
from ped_pipeline.selection.instances import instance_arrays, observed_chunks
from ped_pipeline.selection.learned_centre import bank_forecast
from ped_pipeline.selection.methods import methods
from ped_pipeline.selection.physics import causal_velocity
from ped_pipeline.selection.settings import SelectionSettings
from ped_pipeline.trajectories import DT

PLACES = ("Changchun", "Chongqing")
ALPHAS = (1.0, 10.0, 100.0, 300.0, 1000.0, 3000.0)
VARIANTS = (
    {},
    {"alpha": 100.0},
    {"alpha": 1000.0},
    {"lags": (1, 2, 4, 8, 16, 49)},
    {"heading_rows": 4},
    {"heading_rows": 16},
)
STEPS = 48


def _say(*parts: str) -> None:
    sys.stdout.write(" ".join(parts) + "\n")


def _errors(predicted: np.ndarray, truth: np.ndarray) -> str:
    distance = np.linalg.norm(predicted - truth, axis=-1)
    return f"ADE {distance.mean():.4f} FDE {distance[:, -1].mean():.4f}"


def alpha_choice(chunks: pd.DataFrame, split: pd.DataFrame, instances: pd.DataFrame) -> None:
    place = split[split["intersection"].isin(PLACES)]
    bank = HistoryBank.from_chunks(chunks, set(split["track_id"][split["split"] == "train"]))
    scored = instances[
        instances["track_id"].isin(place["track_id"][place["split"] == "validation"])
    ]
    past = observed_chunks(chunks, scored["chunk_id"])
    positions = np.stack([past[c][:, :2] for c in scored["chunk_id"]])
    p0, v0, truth = instance_arrays(scored)
    t = (np.arange(1, STEPS + 1) * DT)[None, :, None]
    _say(f"{len(scored)} validation instances, {len(bank)} train history chunks")
    _say("constant velocity, measured v0:", _errors(p0[:, None] + v0[:, None] * t, truth))
    causal = causal_velocity(positions)
    _say(
        "constant velocity, causal v0 (8 rows):", _errors(p0[:, None] + causal[:, None] * t, truth)
    )
    for alpha in ALPHAS:
        settings = SelectionSettings(learned_centre=LearnedCentreSettings(alpha=alpha))
        forecast = bank_forecast(bank, STEPS, settings, DT)
        _say(f"ridge alpha {alpha:g}:", _errors(p0[:, None] + forecast.predict(positions), truth))


def _extra(ids: np.ndarray, context: pd.DataFrame, embedding: pd.DataFrame, kind: str) -> list:
    """Extra feature columns of the chunks ``ids``: context (``ctx``) and / or embedding (``emb``)."""
    columns = []
    if "ctx" in kind:
        c = context.reindex(ids)
        on = (c["region"] == "crosswalk").to_numpy(float)
        left = np.nan_to_num(c["crosswalk_remaining_m"].to_numpy(float), nan=0.0)
        standing = np.nan_to_num(c["time_standing_s"].to_numpy(float))
        columns += [on, np.minimum(left, 30), on * np.exp(-left / 3)]
        columns += [(c["motion"] == "standing").to_numpy(float), np.minimum(standing, 30)]
        columns += [(c["region"] == r).to_numpy(float) for r in ("sidewalk", "road")]
    if "emb" in kind:
        columns += list(embedding.reindex(ids).to_numpy(float).T[:16])
    return columns


def context_features(
    chunks: pd.DataFrame, split: pd.DataFrame, instances: pd.DataFrame, data: Path
) -> None:
    from sklearn.linear_model import Ridge  # noqa: PLC0415 (this measurement only)
    from sklearn.pipeline import make_pipeline  # noqa: PLC0415
    from sklearn.preprocessing import StandardScaler  # noqa: PLC0415

    from ped_pipeline.forecast.model import (  # noqa: PLC0415 (the model's own features)
        _constant_velocity,
        _features,
        _turn,
    )

    context = pd.read_parquet(data / "05_model_input" / "chunk_context.parquet")
    embedding = pd.read_parquet(data / "07_model_output" / "embeddings.parquet")
    context, embedding = context.set_index("chunk_id"), embedding.set_index("chunk_id")
    place = split[split["intersection"].isin(PLACES)]
    bank = HistoryBank.from_chunks(chunks, set(split["track_id"][split["split"] == "train"]))
    use = bank.has_continuation
    scored = instances[
        instances["track_id"].isin(place["track_id"][place["split"] == "validation"])
    ]
    past = observed_chunks(chunks, scored["chunk_id"])
    positions = np.stack([past[c][:, :2] for c in scored["chunk_id"]])
    p0, _, truth = instance_arrays(scored)
    settings = LearnedCentreSettings()
    fit_past, fit_future = bank.matched[use, :, :2], bank.continuation[use, 1 : STEPS + 1, :2]
    for kind in ("positions only", "ctx", "emb", "ctx+emb"):
        x, cos, sin, speed = _features(fit_past, settings, DT)
        x = np.column_stack([x, *_extra(bank.chunk_id[use], context, embedding, kind)])
        turned = _turn(fit_future - fit_past[:, -1:], cos, -sin)
        y = (turned - _constant_velocity(speed, STEPS, DT)).reshape(len(x), -1)
        xs, cs, ss, sp = _features(positions, settings, DT)
        xs = np.column_stack([xs, *_extra(scored["chunk_id"].to_numpy(), context, embedding, kind)])
        results = []
        for alpha in (30.0, 100.0, 300.0, 1000.0):
            model = make_pipeline(StandardScaler(), Ridge(alpha=alpha)).fit(x, y)
            correction = model.predict(xs).reshape(len(xs), STEPS, 2)
            path = _turn(_constant_velocity(sp, STEPS, DT) + correction, cs, ss)
            results.append(f"alpha {alpha:g} {_errors(p0[:, None] + path, truth)}")
        _say(f"{kind}:", "; ".join(results))


def cv_variants(chunks: pd.DataFrame, split: pd.DataFrame, instances: pd.DataFrame) -> None:
    for variant in VARIANTS:
        settings = SelectionSettings(
            methods=("learned_centre", "physics"),
            cv_folds=10,
            intersections=PLACES,
            n_jobs=1,
            progress=False,
            learned_centre=LearnedCentreSettings(**variant),
        )
        rows = run_methods(
            instances,
            chunks,
            split,
            None,
            settings=settings,
            options=ReachabilityOptions(dt=DT),
            methods=methods(),
        )
        gauges = gauge_table(rows)
        summary = calibration_summary(
            gauges[gauges["step"] == STEPS], [0.90, 0.95, 0.99], resamples=200
        )
        learned = summary[summary["method"] == "learned_centre"]
        ratios = " / ".join(
            f"{r.area_ratio_to_physics:.3f} [{r.area_ratio_low:.2f}, {r.area_ratio_high:.2f}]"
            for r in learned.itertuples()
        )
        error = np.stack(rows.loc[rows["method"] == "learned_centre", "centre_error_per_step"])
        _say(f"{variant or 'defaults'}: area ÷ box at 90/95/99 % {ratios}; ADE {error.mean():.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("data/sind"))
    parser.add_argument("--alpha-only", action="store_true", help="skip the CV variants")
    parser.add_argument("--context", action="store_true", help="compare context features too")
    args = parser.parse_args()
    folder = args.data / "05_model_input"
    chunks = pd.read_parquet(folder / "chunks.parquet")
    split = pd.read_parquet(folder / "track_split.parquet")
    instances = pd.read_parquet(folder / "reachability_instances.parquet")
    alpha_choice(chunks, split, instances)
    if args.context:
        context_features(chunks, split, instances, args.data)
    if not args.alpha_only:
        cv_variants(chunks, split, instances)


if __name__ == "__main__":
    main()
