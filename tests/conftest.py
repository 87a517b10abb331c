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
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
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
from forked_kedro import KedroServer  # noqa: E402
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
KEDRO_FIXTURES = {
    "project_copy",
    "new_project",
    "run_kedro",
    "demo_processed",
    "sind_processed",
    "sind_run",
    "served_sind_model",
    "small_demo_run",
}
INTEGRATION = "integration"

# The work units of the two xdist workers (``--dist loadgroup --no-loadscope-reorder``,
# docs/testing.md "Scheduling"): a test file is one unit unless its tests name a group
# (``pytest.mark.xdist_group``), as the tests that share one session fixture's Kedro run do. The
# units go out in this order: these first, heaviest first (their costs measured in
# docs/testing.md), so that neither worker is left with a long one at the end; then every other
# unit with an integration test; then the unit tests, which fill the gaps.
# The public ETH/UCY raw files (Social-STGCNN's datasets/raw/all_data), named in the tests' synthetic
# lines: none of their data enters the repository.
ETHUCY_FILES = (
    "biwi_eth",
    "biwi_hotel",
    "students001",
    "students003",
    "crowds_zara01",
    "crowds_zara02",
    "crowds_zara03",
    "uni_examples",
)


HEAVIEST_FIRST = (
    "default_demo",  # the 60-epoch default demo: the longest single test (one run, all training)
    "sind_run",  # kedro run --env=sind in a new interpreter, mlflow models serve, the CLI
    "tests/test_stages.py",  # seven stage runs on SinD, one by one
    "tests/hooks/test_data_root.py",  # twelve runs, two trainings until killed
    "tests/scale/test_tune.py",  # a local Ray cluster, twice
    "tests/pipelines/data_processing/test_data_processing_pipeline.py",
    "small_demo_run",  # one small demo run shared by the metrics, viz and notebook tests
    "tests/hooks/test_run_status_and_provenance.py",
    "tests/predict/test_ethucy_predictor.py",  # an ETH/UCY run through the predictor
    "tests/pipelines/train/test_train_pipeline.py",
    "tests/scale/test_nested_selection.py",  # nested selection on SinD
)


def _work_unit(item: pytest.Item) -> str:
    """The item's xdist group; an item without one gets its file's (what ``loadfile`` did)."""
    names = [m.args[0] if m.args else m.kwargs["name"] for m in item.iter_markers("xdist_group")]
    if len(names) > 1:
        raise pytest.UsageError(f"{item.nodeid} is in more than one xdist_group: {names}")
    if not names:
        names = [item.nodeid.split("::")[0]]
        item.add_marker(pytest.mark.xdist_group(names[0]))
    return names[0]


def _start_rank(unit: str, integration: bool) -> int:
    if unit in HEAVIEST_FIRST:
        return HEAVIEST_FIRST.index(unit)
    return len(HEAVIEST_FIRST) + (0 if integration else 1)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """A test that uses a Kedro fixture must be marked integration (so that the fast tier,
    ``-m "not integration"``, never starts a Kedro run). Each item gets its work unit, and the
    items are ordered by unit as :data:`HEAVIEST_FIRST` says (each unit's items keep their order)."""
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
    units = {item: _work_unit(item) for item in items}
    has_integration = {u for item, u in units.items() if item.get_closest_marker(INTEGRATION)}
    rank = {u: _start_rank(u, u in has_integration) for u in units.values()}
    order = {item: i for i, item in enumerate(items)}
    first = {}
    for item in items:
        first.setdefault(units[item], order[item])
    items.sort(key=lambda item: (rank[units[item]], first[units[item]], order[item]))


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
        patch.setattr(KedroServer, "start", refuse)  # a run forked by a server started earlier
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
def sind_chunk_context(sind_in_process: SimpleNamespace, sind_root: Path):
    """The SinD sample's ``chunk_context`` as data_processing's ``join_chunk_context`` gives it
    (its lights and lanelet maps), in this process."""
    from ped_pipeline.pipelines.data_processing.nodes import join_chunk_context

    params = project_parameters("sind", {"raw_dir": str(sind_root)})
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(PROJECT_ROOT)  # the lanelet maps' paths are relative to the project
        table, _, _ = join_chunk_context(
            sind_in_process.chunks,
            str(sind_root),
            params["dt"],
            params["intersections"],
            params["context"],
            params["reachability"]["regions"],
        )
    return table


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


# This worker's server of Kedro runs: each run a process of its own, forked from a server that
# has imported Kedro, MLflow, torch and the project (tests/forked_kedro.py, docs/testing.md).
KEDRO_SERVER = KedroServer()


def kedro(project: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    """Run the kedro CLI in ``project`` (a real session in its own process)."""
    result = KEDRO_SERVER.run(args, project, os.environ.copy())
    if check and result.returncode != 0:
        raise AssertionError(
            f"kedro {' '.join(args)} failed:\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}"
        )
    return result


def predict_cli(*args: str) -> subprocess.CompletedProcess:
    """``ped-pipeline predict <args>`` as its own process (the console script's entry point)."""
    return subprocess.run(
        [sys.executable, "-m", "ped_pipeline", "predict", *args],
        capture_output=True,
        text=True,
        check=False,
        env=os.environ.copy(),
    )


def predict_cli_in_process(*args: str) -> subprocess.CompletedProcess:
    """``ped-pipeline predict <args>`` in this process, through click as the console script calls
    it (standalone: one ``Error:`` line and exit code 1 for a user error, 2 for a wrong command
    line), without the seconds a new process takes to import torch and MLflow. An exception that
    is not click's exit is raised here, with its traceback."""
    from click.testing import CliRunner

    from ped_pipeline.predict.cli import predict_command

    result = CliRunner().invoke(predict_command, list(args), prog_name="ped-pipeline predict")
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return subprocess.CompletedProcess(args, result.exit_code, result.stdout, result.stderr)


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
    """``kedro <args>`` in ``project`` against the store ``uri`` (its own process, forked from
    :data:`KEDRO_SERVER`); stdout and stderr captured."""
    return KEDRO_SERVER.run(args, project, kedro_env(uri))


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


@pytest.fixture(scope="session")
def sind_run(tmp_path_factory, sind_root: Path) -> SimpleNamespace:
    """``kedro run --env=sind`` (the default pipeline, 2 epochs) in a fresh project copy, logged to
    this worker's store. The predictor, CLI, serving, frame and replay tests read this one run
    (``xdist_group("sind_run")``: one worker runs it); ``log`` is its ``info.log`` as the run left
    it (later runs in the project append to the file)."""
    project = copy_project(tmp_path_factory.mktemp("sind_run") / "project")
    # A new interpreter, not KEDRO_SERVER's fork: its console has what the imports say (warnings)
    result = subprocess.run(
        [sys.executable, "-m", "kedro", "run", "--env=sind"]
        + [f"--params=raw_dir={sind_root},train.max_epochs=2"],
        cwd=project,
        env=kedro_env(TRACKING_URI),
        capture_output=True,
        text=True,
        check=False,
    )
    if result.returncode != 0:
        raise AssertionError(
            f"kedro run --env=sind failed:\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}"
        )
    from mlflow.tracking import MlflowClient

    client = MlflowClient(TRACKING_URI)
    experiment = client.get_experiment_by_name("ped_pipeline_sind")
    [latest] = client.search_runs(
        [experiment.experiment_id], order_by=["attributes.start_time DESC"], max_results=1
    )
    data = project / "data" / "sind"
    return SimpleNamespace(
        project=project,
        result=result,
        log=(project / "info.log").read_text(),
        run_id=latest.info.run_id,
        folder=data / "07_model_output" / "predictor",
        reachable_sets=pd.read_parquet(data / "07_model_output" / "reachable_sets.parquet"),
        chunks=pd.read_parquet(data / "05_model_input" / "chunks.parquet"),
        tracks=pd.read_parquet(data / "03_primary" / "tracks.parquet"),
    )


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def served_sind_model(sind_run: SimpleNamespace, tmp_path_factory) -> Iterator[str]:
    """``mlflow models serve`` of :func:`sind_run`'s model, started once (it takes a while): the
    URL of its ``/invocations``. Stopped at the end of the session."""
    from ped_pipeline.predict.predictor import MODEL_NAME

    port = free_port()
    log = tmp_path_factory.mktemp("served") / "server.log"
    server = subprocess.Popen(
        ["mlflow", "models", "serve", "-m", f"runs:/{sind_run.run_id}/{MODEL_NAME}",
         "--env-manager", "local", "-h", "127.0.0.1", "-p", str(port), "-w", "1"],
        cwd=sind_run.project, start_new_session=True, stdout=log.open("w"), stderr=subprocess.STDOUT,
        env={**kedro_env(TRACKING_URI), "KEDRO_LOGGING_CONFIG": "conf/logging_serving.yml"},
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 180
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/ping", timeout=2):
                    break
            except OSError:
                assert server.poll() is None, log.read_text()[-3000:]
                assert time.monotonic() < deadline, "the model server did not start in 180 s"
                time.sleep(1)
        yield f"http://127.0.0.1:{port}/invocations"
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)


# The small demo through the whole default pipeline, a 2-epoch default encoder.
SMALL_DEMO_RUN = f"{SMALL_DEMO},train.max_epochs=2,train.progress=false,reachability.progress=false"


@pytest.fixture(scope="session")
def small_demo_run(tmp_path_factory) -> SimpleNamespace:
    """``kedro run --pipelines=demo`` of :data:`SMALL_DEMO_RUN` in a fresh project copy, against a
    store of its own (``uri``) that holds this one run. The metrics, kedro viz and notebook tests
    read it (``xdist_group("small_demo_run")``: one worker runs it)."""
    folder = tmp_path_factory.mktemp("small_demo_run")
    project = copy_project(folder / "project")
    uri = store_uri(folder)
    result = kedro_in(project, uri, "run", "--pipelines=demo", f"--params={SMALL_DEMO_RUN}")
    if result.returncode != 0:
        raise AssertionError(
            f"kedro run --pipelines=demo failed:\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}"
        )
    return SimpleNamespace(project=project, uri=uri)
