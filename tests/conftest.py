"""Shared fixtures: an offline, isolated MLflow store; the data_processing outputs of the SinD sample
and of a small demo, computed in this process by the core (unit tests); and project copies run
through Kedro (integration tests).

Two tiers (docs/testing.md): a test that starts a Kedro session or any subprocess (``kedro run``,
the CLI, ``mlflow models serve``, a notebook, Ray) is marked ``integration``; every other test is
a unit test and runs in ``python -m pytest -m "not integration"``. Both rules are checked here: a
test that asks for a Kedro fixture (:data:`KEDRO_FIXTURES`) without the mark stops the collection,
and an unmarked test that starts a subprocess or a Kedro session fails, naming the mark.
"""

from __future__ import annotations

import io
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace


def threads_per_worker() -> int:
    """This xdist worker's equal share of the cores this process may run on (all of them
    without xdist)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, (cores or 1) // int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")))


# In an xdist worker, before numpy or torch is imported, here and in the Kedro runs its tests start
# (they inherit the environment): torch's and the BLAS libraries' threads, so that two workers do
# not each run torch on every core (docs/testing.md). Not in the controller, whose environment the
# workers inherit; a value the user set wins.
if "PYTEST_XDIST_WORKER" in os.environ:
    for _variable in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(_variable, str(threads_per_worker()))

import pandas as pd  # noqa: E402  (after the thread variables)
import pytest  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

# Before anything imports kedro or mlflow: no telemetry, and a throw-away tracking store.
os.environ["KEDRO_DISABLE_TELEMETRY"] = "1"
os.environ["MLFLOW_DISABLE_TELEMETRY"] = "true"
_STORE = Path(tempfile.mkdtemp(prefix="ped_pipeline_mlflow_"))
TRACKING_URI = f"sqlite:///{_STORE / 'mlflow.db'}"
os.environ["MLFLOW_TRACKING_URI"] = TRACKING_URI
# mlflow's import asks for the processor, which Python finds by running `uname -p` once (then
# cached): ask here, so that a unit test whose fixture first imports mlflow runs no subprocess.
platform.processor()

PROJECT_ROOT = Path(__file__).resolve().parents[1]
SIND = PROJECT_ROOT / "data" / "sind" / "01_raw"
LAYERS = (
    "01_raw",
    "02_intermediate",
    "03_primary",
    "04_feature",
    "05_model_input",
    "06_models",
    "07_model_output",
    "08_reporting",
)

# Fixtures that run Kedro (a session in a subprocess) or hand a test a project to run it in.
KEDRO_FIXTURES = {"project_copy", "new_project", "run_kedro", "demo_processed", "sind_processed"}
INTEGRATION = "integration"


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """A test that uses a Kedro fixture must be marked integration (so that the fast tier,
    ``-m "not integration"``, never starts a Kedro run)."""
    unmarked = [
        f"{item.nodeid} (uses {', '.join(sorted(KEDRO_FIXTURES & set(item.fixturenames)))})"
        for item in items
        if KEDRO_FIXTURES & set(getattr(item, "fixturenames", ()))
        and item.get_closest_marker(INTEGRATION) is None
    ]
    if unmarked:
        raise pytest.UsageError(
            "tests that use a Kedro fixture must be marked @pytest.mark.integration "
            "(docs/testing.md): " + "; ".join(unmarked)
        )


@contextmanager
def _no_process_unless_integration(item: pytest.Item) -> Iterator[None]:
    """Outside an integration test, starting a subprocess or a Kedro session fails."""
    if item.get_closest_marker(INTEGRATION) is not None:
        yield
        return

    def refuse(*args, **kwargs):
        raise AssertionError(
            f"{item.nodeid} starts a subprocess or a Kedro session: mark it "
            "@pytest.mark.integration, or give it its inputs from the core (docs/testing.md)"
        )

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(subprocess.Popen, "_execute_child", refuse)
        patch.setattr("kedro.framework.session.KedroSession.create", refuse)
        yield


# Around the setup too, so that a module or session fixture a unit test sets up is held to it.
@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item: pytest.Item):
    with _no_process_unless_integration(item):
        return (yield)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item):
    with _no_process_unless_integration(item):
        return (yield)


@pytest.fixture(scope="module", autouse=True)
def _tracking_store_of_this_file() -> Iterator[None]:
    """``mlflow.set_tracking_uri`` holds for the whole process (it also sets MLFLOW_TRACKING_URI):
    after each module the store above applies again, in whatever order the files run (xdist)."""
    yield
    mlflow = sys.modules.get("mlflow")  # not imported: nothing set a tracking URI
    if mlflow is not None:
        mlflow.set_tracking_uri(None)
    os.environ["MLFLOW_TRACKING_URI"] = TRACKING_URI


@pytest.fixture(scope="session")
def sind_root() -> Path:
    """The real SinD sample that ships with the project (data/sind/01_raw)."""
    if not SIND.is_dir():
        pytest.fail(f"the SinD sample is missing at {SIND}")
    return SIND


# A small demo: 40 pedestrians in 2 recordings of 5 min (~300 chunks).
SMALL_DEMO = "demo.n_pedestrians=40,demo.n_recordings=2,demo.recording_duration_s=300"


def runtime_params(params: str) -> dict:
    """``--params`` of ``kedro run`` as Kedro parses them (``a.b=1,c=x`` → nested, typed)."""
    return OmegaConf.to_container(OmegaConf.from_dotlist(params.split(",")))


def project_parameters(env: str, runtime: dict) -> dict:
    """The parameters ``kedro run --env=<env>`` of this project resolves, ``runtime`` on top."""
    from kedro.config import OmegaConfigLoader

    from ped_pipeline.settings import CONFIG_LOADER_ARGS

    loader = OmegaConfigLoader(
        str(PROJECT_ROOT / "conf"), **{**CONFIG_LOADER_ARGS, "runtime_params": runtime}, env=env
    )
    return loader["parameters"]


def read_back(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` as the next stage gets it: saved to Parquet and loaded (the catalog's datasets)."""
    buffer = io.BytesIO()
    table.to_parquet(buffer)
    return pd.read_parquet(buffer)


def data_processing_in_process(raw_dir: Path, params: dict) -> SimpleNamespace:
    """What the data_processing pipeline gives for the recordings below ``raw_dir``, from the core
    functions its nodes call (pipelines/data_processing/nodes.py), with no Kedro session."""
    from ped_pipeline.datasets.recordings import RecordingsDataset
    from ped_pipeline.settings import RAW_TRACK_FILE
    from ped_pipeline.trajectories import (
        ChunkingSettings,
        IngestSettings,
        chunk_tracks,
        drop_stationary,
        ingest_recordings,
        split_tracks,
    )

    settings = IngestSettings.from_params(
        **{k: params[k] for k in ("raw_format", "frame_rate", "dt", "strict", "ingest")}
    )
    chunking = ChunkingSettings.from_params(params["chunking"])
    suffix = RAW_TRACK_FILE[settings.raw_format]
    ingested, quarantine, _ = ingest_recordings(
        RecordingsDataset(str(raw_dir), suffix).load(),
        settings,
        intersections=params["intersections"],
        suffix=suffix,
    )
    tracks, _ = drop_stationary(
        ingested, params["filter"]["stationary_rule"], params["filter"]["max_speed_below"]
    )
    chunks, _ = chunk_tracks(tracks, chunking.chunk_length, chunking.min_chunk_length)
    split = params["split"]
    track_split = split_tracks(
        chunks.drop_duplicates("track_id"),
        split["fractions"],
        split["seed"],
        split["test_recordings"] or (),
    )
    return SimpleNamespace(
        tracks=read_back(tracks),
        chunks=read_back(chunks),
        track_split=read_back(track_split),
        quarantine=read_back(quarantine),
    )


@pytest.fixture(scope="session")
def sind_in_process(sind_root: Path) -> SimpleNamespace:
    """The SinD sample's tracks, chunks, track_split and quarantine, as ``kedro run --env=sind
    --pipelines=data_processing`` writes them (``sind_processed``), computed in this process."""
    return data_processing_in_process(
        sind_root, project_parameters("sind", {"raw_dir": str(sind_root)})
    )


@pytest.fixture(scope="session")
def demo_in_process(tmp_path_factory) -> SimpleNamespace:
    """The small demo (:data:`SMALL_DEMO`) generated and processed in this process, as ``kedro run
    --pipelines=demo_data,data_processing`` gives it (``demo_processed``): its tracks, chunks,
    track_split, quarantine and ground truth per chunk, and ``params`` (:data:`SMALL_DEMO`)."""
    from ped_pipeline.datasets.recordings import RecordingsDataset
    from ped_pipeline.demo import DemoConfig, generate_demo

    # The demo's recordings in SinD's columns, and its truth per chunk, are made by these nodes only.
    from ped_pipeline.pipelines.demo_data.nodes import (
        KEDRO_ONLY,
        demo_ground_truth,
        demo_recordings,
    )

    params = project_parameters("base", runtime_params(SMALL_DEMO))
    demo = {k: v for k, v in params["demo"].items() if k not in KEDRO_ONLY}
    tracks = generate_demo(DemoConfig.from_params(demo)).tracks
    raw = tmp_path_factory.mktemp("demo") / "01_raw" / "demo"
    RecordingsDataset(str(raw)).save(demo_recordings(tracks, str(raw), str(raw)))
    _, ground_truth = demo_ground_truth(tracks, params["chunking"])
    processed = data_processing_in_process(raw, params)
    return SimpleNamespace(
        **vars(processed), ground_truth=read_back(ground_truth), params=SMALL_DEMO
    )


def copy_project(target: Path) -> Path:
    """A runnable copy of the project's configuration (the package itself is installed)."""
    target.mkdir(parents=True, exist_ok=True)
    shutil.copy(PROJECT_ROOT / "pyproject.toml", target / "pyproject.toml")
    shutil.copytree(PROJECT_ROOT / "conf", target / "conf", ignore=shutil.ignore_patterns("local"))
    (target / "conf" / "local").mkdir()
    (target / "src").mkdir()  # Kedro wants a source folder; the code is the installed package
    for layer in LAYERS:
        (target / "data" / layer).mkdir(parents=True, exist_ok=True)
    return target


@pytest.fixture
def project_copy(tmp_path: Path) -> Path:
    """A fresh copy of the project in a temp folder."""
    return copy_project(tmp_path / "project")


def kedro(project: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    """Run the kedro CLI in ``project`` (a real session in its own process)."""
    result = subprocess.run(
        [sys.executable, "-m", "kedro", *args],
        cwd=project,
        capture_output=True,
        text=True,
        env=os.environ.copy(),
        check=False,
    )
    if check and result.returncode != 0:
        raise AssertionError(
            f"kedro {' '.join(args)} failed:\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}"
        )
    return result


@pytest.fixture(scope="session")
def new_project(tmp_path_factory) -> Callable[[str], Path]:
    """``new_project("name")``: a fresh project copy in a session temp folder (for session-scoped
    runs shared by a module's tests)."""
    return lambda name: copy_project(tmp_path_factory.mktemp(name) / "project")


@pytest.fixture(scope="session")
def run_kedro() -> Callable[..., subprocess.CompletedProcess]:
    """``run_kedro(project, "run", "--pipelines=x", check=True)``."""
    return kedro


def processed(project: Path, data: Path, **extra) -> SimpleNamespace:
    """The data_processing outputs of ``project`` below ``data``."""
    return SimpleNamespace(
        project_path=project,
        data_root=data,
        tracks=pd.read_parquet(data / "03_primary" / "tracks.parquet"),
        chunks=pd.read_parquet(data / "05_model_input" / "chunks.parquet"),
        track_split=pd.read_parquet(data / "05_model_input" / "track_split.parquet"),
        quarantine=pd.read_parquet(data / "08_reporting" / "quarantine.parquet"),
        **extra,
    )


# A tiny encoder: the runs here test what surrounds training, not training.
TINY_TRAIN = (
    "train.model.d_model=16,train.model.n_heads=2,train.model.n_layers=1,train.model.d_ff=32,"
    "train.batch_size=256,train.progress=false"
)


def store_uri(folder: Path) -> str:
    return f"sqlite:///{folder / 'mlflow.db'}"


def kedro_env(uri: str) -> dict[str, str]:
    return {**os.environ, "MLFLOW_TRACKING_URI": uri}


def kedro_in(project: Path, uri: str, *args: str) -> subprocess.CompletedProcess:
    """``kedro <args>`` in ``project`` against the store ``uri``; stdout and stderr captured."""
    return subprocess.run(
        [sys.executable, "-m", "kedro", *args],
        cwd=project,
        env=kedro_env(uri),
        capture_output=True,
        text=True,
        check=False,
    )


@pytest.fixture(scope="session")
def demo_processed(tmp_path_factory) -> SimpleNamespace:
    """A project copy on which the small demo was generated and run through data_processing."""
    project = copy_project(tmp_path_factory.mktemp("demo") / "project")
    kedro(project, "run", "--pipelines=demo_data,data_processing", f"--params={SMALL_DEMO}")
    data = project / "data"
    return processed(
        project,
        data,
        env="base",
        params=SMALL_DEMO,
        ground_truth=pd.read_parquet(data / "01_raw/demo/ground_truth_chunks.parquet"),
    )


@pytest.fixture(scope="session")
def sind_processed(tmp_path_factory, sind_root: Path) -> SimpleNamespace:
    """A project copy on which ``kedro run --env=sind --pipelines=data_processing`` ran on the sample."""
    project = copy_project(tmp_path_factory.mktemp("sind") / "project")
    kedro(
        project, "run", "--env=sind", "--pipelines=data_processing", f"--params=raw_dir={sind_root}"
    )
    return processed(project, project / "data" / "sind", env="sind")
