"""The predictor on a real small run of the SinD sample: the Python API, the equality with the
evaluation's sets, the CLI on a SinD and an xy file, and the MLflow model served over HTTP."""

from __future__ import annotations

import json
import urllib.error
import urllib.request
from pathlib import Path

import mlflow
import numpy as np
import pandas as pd
import pytest
from conftest import predict_cli, predict_cli_in_process

from ped_pipeline.predict import Observed, PredictInputError, read_track_file
from ped_pipeline.predict.bundle import read_bundle
from ped_pipeline.predict.predictor import MODEL_NAME, Predictor

# kedro runs, the CLI and mlflow models serve; the sind_run fixture (conftest.py), run once for
# the files of its group
pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("sind_run")]


SIND_FILE = Path("Changchun/changchun_pudong_507_009/Ped_smoothed_tracks.csv")
FEATURES = ["x", "y", "vx", "vy", "ax", "ay"]


@pytest.fixture(scope="module")
def predictor(sind_run) -> Predictor:
    return Predictor.from_run(sind_run.run_id)


def test_the_model_is_logged_with_the_runs_own_example_and_no_warning(sind_run) -> None:
    console = sind_run.result.stdout + sind_run.result.stderr
    assert "WARNING" not in console, [line for line in console.splitlines() if "WARNING" in line]
    assert " - WARNING - " not in sind_run.log
    model = mlflow.models.Model.load(f"runs:/{sind_run.run_id}/{MODEL_NAME}")
    example = model.load_input_example(
        mlflow.artifacts.download_artifacts(f"runs:/{sind_run.run_id}/{MODEL_NAME}")
    )
    # one chunk of the run's own data, where the run has history
    [intersection] = example["intersection"].unique()
    rows = sind_run.chunks[sind_run.chunks["intersection"] == intersection]
    matches = rows.groupby("chunk_id").filter(
        lambda chunk: (
            len(chunk) == len(example)
            and np.allclose(chunk[FEATURES].to_numpy(), example[FEATURES].to_numpy())
        )
    )
    assert matches["chunk_id"].nunique() == 1
    [answer] = Predictor.from_run(sind_run.run_id).predict(example)
    assert answer.intersection == intersection and len(answer.sets) == 48


def test_the_api_in_five_lines(sind_run, sind_root: Path) -> None:
    from ped_pipeline.predict import Predictor, read_track_file

    predictor = Predictor.from_run(sind_run.run_id)
    observed = read_track_file(sind_root / SIND_FILE)[:3]
    answers = predictor.predict(observed, intersection="Changchun")

    assert [a.pedestrian for a in answers] == [o.pedestrian for o in observed]
    assert predictor.default_recorded and predictor.level == 0.95
    for answer in answers:
        # the default answer: the run's default method, calibrated at the run's level
        assert answer.method == predictor.default_method
        assert answer.intersection == "Changchun" and not answer.new_intersection
        assert (answer.level, answer.fold) == (0.95, "validation")
        assert answer.calibration == "calibrated to 0.95 (split conformal, fold validation)"
        assert [s.step for s in answer.sets] == list(range(1, 49))
        first = answer.sets[0]
        assert first.area > 0 and np.isclose(first.t, 0.1001)
        # the polygon is the zonotope's: its shoelace area is the set's area
        x, y = first.vertices.T
        assert np.isclose(0.5 * abs(x @ np.roll(y, 1) - y @ np.roll(x, 1)), first.area)
        if answer.status == "ok" and answer.method.endswith("_clusters"):
            assert answer.clusters and answer.distance is not None and answer.k > 0


def test_the_default_method_is_the_smallest_of_the_runs_table_and_named(sind_run) -> None:
    table = pd.read_csv(sind_run.project / "data/sind/08_reporting/default_method.csv")
    recorded = json.loads((sind_run.folder / "default_method.json").read_text())
    assert set(table["method"]) == {
        "baseline",
        "labeling",
        "raw_clusters",
        "transformer_clusters",
        "learned_centre",
        "physics",
    }  # conf/sind's methods: the predictor serves every one of them
    finite = table[np.isfinite(table["mean_area"])]
    smallest = finite.loc[finite["mean_area"].idxmin(), "method"]
    box = float(table.loc[table["method"] == "physics", "mean_area"].iloc[0])
    expected = smallest if finite["mean_area"].min() < box else "physics"
    assert recorded["method"] == expected == table.loc[table["default"], "method"].iloc[0]
    assert recorded["level"] == 0.95 and (table["level"] == 0.95).all()
    console = sind_run.result.stdout + sind_run.result.stderr
    assert f"default answer: {expected}" in console


def test_sets_equal_the_evaluations_for_the_evaluated_instances(sind_run, predictor) -> None:
    sets = sind_run.reachable_sets
    methods = [m for m in predictor.methods if m in set(sets["method"])]
    assert {"transformer_clusters", "raw_clusters", "baseline", "physics"} <= set(methods)
    chunks = sind_run.chunks.sort_values(["chunk_id", "step"])
    instances = sets.drop_duplicates("instance_id")
    values = {
        cid: g[FEATURES].to_numpy()
        for cid, g in chunks[chunks["chunk_id"].isin(instances["chunk_id"])].groupby("chunk_id")
    }
    observed = [
        Observed(row.instance_id, values[row.chunk_id], row.intersection)
        for row in instances.itertuples()
    ]
    answers = predictor.predict(observed, methods=methods, level="none")
    got = {(a.pedestrian, a.method): a for a in answers}
    assert len(got) == len(sets)
    for row in sets.itertuples():
        answer = got[(row.instance_id, row.method)]
        assert answer.status == row.status, (row.instance_id, row.method)
        if row.method != "physics":
            assert answer.k == row.k_chunks
        np.testing.assert_allclose(
            [s.area for s in answer.sets], row.area_per_step, rtol=1e-9, atol=1e-12
        )


def test_an_intersection_without_history_is_served_with_fallbacks(sind_run, sind_root) -> None:
    bundle = read_bundle(sind_run.folder)
    chunks = bundle.history_chunks
    bundle.history_chunks = chunks[chunks["intersection"] != "Changchun"]
    bundle.history_embeddings = None
    predictor = Predictor.from_bundle(bundle)
    observed = read_track_file(sind_root / SIND_FILE, intersection="Changchun")[:2]
    answers = predictor.predict(
        observed, methods=["baseline", "all_history", "raw_clusters"], level="none"
    )
    by_method = {a.method: a for a in answers[:3]}
    assert all(a.new_intersection for a in answers)
    assert by_method["baseline"].status.startswith("fallback_physics")
    assert by_method["all_history"].status.startswith("fallback_physics")
    assert len(by_method["raw_clusters"].sets) == 48


def test_bad_inputs_are_answered_and_the_next_request_served(predictor, sind_root) -> None:
    good = read_track_file(sind_root / SIND_FILE, intersection="Changchun")[0]
    bad = {
        "need >= 50 samples, got 5": pd.DataFrame(good.past[:5], columns=FEATURES),
        "NaN/inf": pd.DataFrame(np.where(np.eye(50, 6) > 0, np.nan, good.past), columns=FEATURES),
        "missing columns vx": pd.DataFrame(good.past[:, :2], columns=["x", "y"]),
        "far outside every intersection": Observed("p", good.past + [5e4, 5e4, 0, 0, 0, 0]),
        "unknown method(s) ['teleport']": good,
    }
    for message, observed in bad.items():
        with pytest.raises(PredictInputError) as caught:
            predictor.predict(observed, methods="teleport" if "teleport" in message else None)
        assert message in caught.value.message
    assert len(predictor.predict(good)[0].sets) == 48
    # any intersection is served: a new one is flagged, not refused
    [new] = predictor.predict(Observed("p", good.past, "Atlantis"))
    assert new.new_intersection and new.intersection == "Atlantis" and len(new.sets) == 48


def test_cli_on_a_sind_file_and_an_xy_file(sind_run, sind_root, tmp_path, monkeypatch) -> None:
    """The first call is the console script's own process (the model from the run's URI, the
    sets and their figure); the others go through the same click command in this process."""
    monkeypatch.chdir(sind_run.project)
    model = f"runs:/{sind_run.run_id}/{MODEL_NAME}"
    out, png = tmp_path / "sets.geojson", tmp_path / "sets.png"
    done = predict_cli(
        "--model",
        model,
        "--tracks",
        str(sind_root / SIND_FILE),
        "--track-id",
        "P1",
        "--out",
        str(out),
        "--plot",
        str(png),
    )
    assert done.returncode == 0, done.stderr
    features = json.loads(out.read_text())["features"]
    assert len(features) == 48 and {f["properties"]["pedestrian"] for f in features} == {"P1"}
    assert png.stat().st_size > 10_000

    raw = pd.read_csv(sind_root / SIND_FILE)
    track = raw[raw["track_id"] == "P1"]
    xy = tmp_path / "walk.txt"  # frame, agent id, x, y at 10 Hz
    xy.write_text(
        "\n".join(f"{f} 7 {x:.6f} {y:.6f}" for f, x, y in track[["frame_id", "x", "y"]].to_numpy())
    )
    done = predict_cli_in_process(
        "--model",
        str(sind_run.folder),
        "--tracks",
        str(xy),
        "--intersection",
        "Changchun",
        "--method",
        "raw_clusters",
        "--method",
        "physics",
        "--out",
        str(out),
    )
    assert done.returncode == 0, done.stderr
    features = json.loads(out.read_text())["features"]
    assert {f["properties"]["method"] for f in features} == {"raw_clusters", "physics"}

    # a new intersection, named: served, flagged in the JSON and GeoJSON, said on stderr
    answers_json = tmp_path / "sets.json"
    done = predict_cli_in_process(
        "--model",
        str(sind_run.folder),
        "--tracks",
        str(xy),
        "--intersection",
        "Xian",
        "--method",
        "baseline",
        "--method",
        "raw_clusters",
        "--out",
        str(out),
        "--json",
        str(answers_json),
    )
    assert done.returncode == 0, done.stderr
    assert "intersection Xian is new to this run" in done.stderr
    answers = {a["method"]: a for a in json.loads(answers_json.read_text())}
    assert all(a["new_intersection"] and a["intersection"] == "Xian" for a in answers.values())
    assert answers["baseline"]["status"] == "fallback_physics:no_own_intersection_history"
    assert answers["raw_clusters"]["level"] == 0.95 and answers["raw_clusters"]["fold"]
    assert all(f["properties"]["new_intersection"] for f in json.loads(out.read_text())["features"])
    done = predict_cli_in_process(
        "--model",
        str(sind_run.folder),
        "--tracks",
        str(xy),
        "--intersection",
        "Changchun",
        "--level",
        "none",
        "--out",
        str(out),
        "--json",
        str(answers_json),
    )
    assert done.returncode == 0, done.stderr
    [raw] = json.loads(answers_json.read_text())
    assert raw["level"] is None and raw["calibration"] == "uncalibrated"

    failed = predict_cli_in_process(
        "--model",
        model,
        "--tracks",
        str(sind_root / SIND_FILE),
        "--level",
        "0.99",
        "--method",
        "teleport",
        "--out",
        str(out),
    )
    assert failed.returncode == 1
    assert failed.stderr.strip().splitlines()[-1].startswith("Error: unknown method(s)")


def _post(url: str, body: dict) -> tuple[int, str]:
    request = urllib.request.Request(
        url, json.dumps(body).encode(), {"Content-Type": "application/json"}
    )
    try:
        with urllib.request.urlopen(request, timeout=120) as response:
            return response.status, response.read().decode()
    except urllib.error.HTTPError as error:
        return error.code, error.read().decode()


def test_served_model_answers_sets_and_bad_input(sind_run, served_sind_model, sind_root) -> None:
    url = served_sind_model
    past = read_track_file(sind_root / SIND_FILE, track_id="P1")[0].past
    table = pd.DataFrame(past, columns=FEATURES).assign(pedestrian="P1", intersection="Changchun")
    body = {"dataframe_split": table.to_dict(orient="split", index=False)}
    status, text = _post(url, body)
    assert status == 200, text
    [answer] = json.loads(text)["predictions"]
    default = json.loads((sind_run.folder / "default_method.json").read_text())["method"]
    assert answer["method"] == default and len(answer["sets"]) == 48
    assert (answer["level"], answer["fold"]) == (0.95, "validation")
    assert answer["calibration"].startswith("calibrated to 0.95")
    assert answer["new_intersection"] is False

    # a new intersection over HTTP, raw sets asked explicitly
    elsewhere = table.assign(intersection="Xian", method="baseline,raw_clusters", level="none")
    status, text = _post(url, {"dataframe_split": elsewhere.to_dict(orient="split", index=False)})
    assert status == 200, text
    answers = {a["method"]: a for a in json.loads(text)["predictions"]}
    assert all(a["new_intersection"] and a["intersection"] == "Xian" for a in answers.values())
    assert answers["baseline"]["status"] == "fallback_physics:no_own_intersection_history"
    assert all(a["level"] is None for a in answers.values())
    assert all(len(a["sets"]) == 48 for a in answers.values())
    # a number as the level
    status, text = _post(
        url, {"dataframe_split": table.assign(level=0.9).to_dict(orient="split", index=False)}
    )
    assert status == 200, text
    assert json.loads(text)["predictions"][0]["level"] == 0.9

    short = {"dataframe_split": table.iloc[:5].to_dict(orient="split", index=False)}
    status, text = _post(url, short)
    assert status == 400 and "need >= 50 samples, got 5" in text
    status, _ = _post(url, body)
    assert status == 200


def test_from_project_and_folder_give_the_runs_predictor(sind_run, predictor, sind_root) -> None:
    observed = read_track_file(sind_root / SIND_FILE, intersection="Changchun")[:2]
    expected = [a.to_dict() for a in predictor.predict(observed, methods=["raw_clusters"])]
    for other in (
        Predictor.from_project(sind_run.project, env="sind"),
        Predictor.from_folder(sind_run.folder),
    ):
        assert [a.to_dict() for a in other.predict(observed, methods=["raw_clusters"])] == expected


def test_a_lambda_table_scales_the_sets_about_their_centres(sind_run, sind_root) -> None:
    bundle = read_bundle(sind_run.folder)
    steps = np.arange(1, 49)
    bundle.calibration = pd.DataFrame(
        {
            "method": "raw_clusters",
            "level": 0.9,
            "step": steps,
            "fold": "all",
            "n": 100,
            "rank": 91,
            "lambda": 1.0 + steps / 48,  # λ_k: 1.02 … 2
        }
    )
    predictor = Predictor.from_bundle(bundle)
    observed = read_track_file(sind_root / SIND_FILE, intersection="Changchun")[:1]
    [plain] = predictor.predict(observed, methods=["raw_clusters"], level="none")
    [scaled] = predictor.predict(observed, methods=["raw_clusters"], level=0.9)
    assert plain.calibration == "uncalibrated" and scaled.level == 0.9
    assert scaled.calibration.startswith("calibrated to 0.9")
    for k, (a, b) in enumerate(zip(plain.sets, scaled.sets, strict=True), start=1):
        np.testing.assert_allclose(b.zonotope.center, a.zonotope.center)
        np.testing.assert_allclose(b.area, (1 + k / 48) ** 2 * a.area, rtol=1e-9)
    with pytest.raises(PredictInputError, match="calibrated levels: 0.9"):
        predictor.predict(observed, methods=["raw_clusters"], level=0.95)
    with pytest.raises(PredictInputError, match="no λ at level 0.9"):
        predictor.predict(observed, methods=["baseline"], level=0.9)
