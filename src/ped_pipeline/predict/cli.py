"""``ped-pipeline predict``: reachable sets of the pedestrians of a track file (docs/predict.md).

Exit codes: 0 sets written; 1 a problem with the input or the model (a
:class:`~ped_pipeline.errors.UserError`), said in one line (``Error: …``); 2 a wrong command line
(click's usage error).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import click

from ped_pipeline.errors import UserError

from .observed import PredictInputError, read_track_file
from .process import settle_for_serving


@contextmanager
def one_line_errors() -> Iterator[None]:
    """A :class:`UserError` as click's one line ``Error: <message>`` with exit code 1."""
    try:
        yield
    except UserError as error:
        raise click.ClickException(error.message) from error


def load_predictor(model: str):
    """A :class:`~.predictor.Predictor` from an MLflow model URI or a folder, or a one-line error."""
    from .predictor import Predictor

    try:
        if Path(model).exists():
            return Predictor.from_folder(model)
        return Predictor.from_model(model)
    except UserError:
        raise
    except Exception as error:  # MLflow, files: say what failed in one line
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise UserError(
            f"cannot load the model {model!r}: {first} (give runs:/<run_id>/<name>, models:/<id>, "
            "models:/<name>/<version> or a predictor folder)"
        ) from error


def answer_notes(predictor, predictions, *, methods: bool) -> list[str]:
    """What a user should know about the answers besides the sets: raw sets for lack of a λ
    table, a default method the folder does not record, intersections new to the run."""
    notes = []
    if not predictor.calibrated:
        notes.append("this run has no calibration table: the sets are uncalibrated")
    if not methods and not predictor.default_recorded:
        notes.append(
            f"the model records no default method (written by an older version): answered with "
            f"{predictor.default_method}"
        )
    new = sorted({p.intersection for p in predictions if p.new_intersection})
    if new:
        notes.append(
            f"intersection {', '.join(new)} is new to this run: methods needing its history "
            "fell back (status), relative-frame methods and the box predict"
        )
    return notes


@click.command(name="predict", context_settings={"help_option_names": ["-h", "--help"]})
@click.option(
    "--model",
    required=True,
    help="MLflow model URI (runs:/<run_id>/reachable_sets_predictor, models:/<id>, "
    "models:/<name>/<version>) or a folder (a run's data/07_model_output/predictor).",
)
@click.option(
    "--tracks",
    required=True,
    type=click.Path(dir_okay=False, path_type=Path),
    help="A SinD Ped_smoothed_tracks.csv, an xy file (frame, agent id, x, y) or an ETH/UCY file "
    "(frame ped x y, no header).",
)
@click.option(
    "--track-id",
    default=None,
    help="Only this track (default: every track with the run's observed window, from its last "
    "samples: 50 for SinD, 8 for ETH/UCY).",
)
@click.option(
    "--method",
    "methods",
    multiple=True,
    help="Selection method (repeatable; default: the run's default method, the smallest "
    "calibrated one on its train + validation tracks).",
)
@click.option(
    "--level",
    default=None,
    help="Coverage level of the run's calibration, e.g. 0.99 (default: the run's predict.level), "
    "or none for the raw, uncalibrated sets.",
)
@click.option(
    "--intersection",
    default=None,
    help="The tracks' intersection (default: inferred from their position); any name: one the "
    "run has no history of is served (methods needing its history fall back).",
)
@click.option(
    "--format",
    "raw_format",
    type=click.Choice(["sind", "xy", "ethucy"]),
    default=None,
    help="File format (default: from the header; an ETH/UCY file has none: name it).",
)
@click.option(
    "--frame-rate",
    type=float,
    default=10.0,
    show_default=True,
    help="xy and ETH/UCY files: frames per second of the frame numbers (ETH/UCY: 25).",
)
@click.option(
    "--out",
    required=True,
    type=click.Path(dir_okay=False, path_type=Path),
    help="GeoJSON file of the sets.",
)
@click.option(
    "--plot",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="PNG of the tracks and sets over the regions.",
)
@click.option(
    "--json",
    "json_out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also the full answer as JSON.",
)
def predict_command(  # noqa: PLR0913, PLR0917 (one argument per option)
    model: str,
    tracks: Path,
    track_id: str | None,
    methods: tuple[str, ...],
    level: str | None,
    intersection: str | None,
    raw_format: str | None,
    frame_rate: float,
    out: Path,
    plot: Path | None,
    json_out: Path | None,
) -> None:
    """Predict the reachable sets R_1 … R_48 of the pedestrians in TRACKS with a trained run."""
    with one_line_errors():
        from .geojson import write_geojson

        logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s")

        if not tracks.is_file():  # before a model is loaded
            raise PredictInputError(f"{tracks}: no such file")
        predictor = load_predictor(model)
        # read as the run read its chunks: its dt, window and kinematics (ETH/UCY's grid is 0.4 s)
        observed = read_track_file(
            tracks,
            raw_format=raw_format,
            track_id=track_id,
            frame_rate=frame_rate,
            intersection=intersection,
            settings=predictor.ingest,
        )
        # SinD's intersections share coordinates: a file below an intersection's folder is of it.
        where = intersection or next(
            (part for part in tracks.resolve().parts if part in predictor.intersections), None
        )
        predictions = predictor.predict(
            observed, intersection=where, methods=list(methods) or None, level=level
        )
        write_geojson(predictions, out)
        if json_out is not None:
            from .result import answers_as_dicts

            json_out.parent.mkdir(parents=True, exist_ok=True)
            json_out.write_text(json.dumps(answers_as_dicts(predictions)))
        if plot is not None:
            from .plot import prediction_figure

            plot.parent.mkdir(parents=True, exist_ok=True)
            prediction_figure(observed, predictions, predictor.regions).savefig(plot, dpi=110)
        for note in answer_notes(predictor, predictions, methods=bool(methods)):
            click.echo(f"Note: {note}", err=True)
        calibration = predictions[0].calibration if predictions else ""
        click.echo(
            f"{len(observed)} pedestrian(s) × {len(predictions) // max(1, len(observed))} method(s), "
            f"{calibration}: {out}" + (f", {plot}" if plot else "")
        )


@click.command(name="replay", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--model", required=True, help="MLflow model URI or a predictor folder (as predict).")
@click.option(
    "--tracks",
    required=True,
    type=click.Path(dir_okay=False, path_type=Path),
    help="The recording: a SinD Ped_smoothed_tracks.csv or an xy file.",
)
@click.option(
    "--from",
    "start_s",
    type=float,
    default=None,
    help="First tick (s; default: when a window first fills).",
)
@click.option(
    "--to", "end_s", type=float, default=None, help="Last tick (s; default: 60 s after --from)."
)
@click.option(
    "--realtime", is_flag=True, help="Pace the ticks at 10 Hz (default: as fast as possible)."
)
@click.option(
    "--method",
    "methods",
    multiple=True,
    help="Selection method (repeatable; default transformer_clusters).",
)
@click.option(
    "--level", type=float, default=None, help="Calibration level (default: the run's lowest)."
)
@click.option(
    "--intersection", default=None, help="The recording's intersection (default: from its folder)."
)
@click.option(
    "--format",
    "raw_format",
    type=click.Choice(["sind", "xy"]),
    default=None,
    help="File format (default: from the header).",
)
@click.option(
    "--frame-rate", type=float, default=10.0, show_default=True, help="xy files: frames per second."
)
@click.option(
    "--threads",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="torch threads while replaying (1: one core, as the latency targets).",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("replay"),
    show_default=True,
    help="Folder of the latency table, its summary, the plotly figure (JSON, HTML) and the GIF.",
)
def replay_command(  # noqa: PLR0913, PLR0917 (one argument per option)
    model: str,
    tracks: Path,
    start_s: float | None,
    end_s: float | None,
    realtime: bool,
    methods: tuple[str, ...],
    level: float | None,
    intersection: str | None,
    raw_format: str | None,
    frame_rate: float,
    threads: int,
    out: Path,
) -> None:
    """Predict every 10 Hz tick of the recording TRACKS, each pedestrian from its past only
    (docs/predict.md, "Replay")."""
    with one_line_errors():
        from .replay import read_recording, replay_recording, resolve_intersection, write_replay

        logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s")
        predictor = load_predictor(model)
        settle_for_serving()  # many frames timed one after the other
        recording = read_recording(
            tracks, raw_format=raw_format, frame_rate=frame_rate, settings=predictor.ingest
        )
        replay = replay_recording(
            predictor,
            recording,
            intersection=resolve_intersection(predictor, tracks, intersection),
            start_s=start_s,
            end_s=end_s,
            methods=list(methods) or None,
            level=level,
            realtime=realtime,
            threads=threads,
        )
        write_replay(replay, out)
        s = replay.summary()
        click.echo(
            f"{s['ticks']} ticks {s['from_s']:g}…{s['to_s']:g} s, up to {s['pedestrians_max']} "
            f"pedestrians: wall p50 {s['wall_ms_p50']} / p95 {s['wall_ms_p95']} / max "
            f"{s['wall_ms_max']} ms, {s['over_budget']} over {s['budget_ms']:g} ms, "
            f"{s['deadline_fallbacks']} deadline fallbacks: {out}"
        )
