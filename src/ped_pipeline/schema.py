"""Every parameter of the project, in one place: :class:`Parameters` lists each top-level key of
``conf/*/parameters_*.yml`` with its section class (docs/runs.md, "Parameters").

Each section class lives beside its domain and states its keys' types, defaults and meanings
(``ped_pipeline.parameter_model.section``). The pre-run check (``hooks/parameters.py``) derives the
known keys from :class:`Parameters` (:func:`known_keys`) and checks every value with it; the nodes
build the same classes from their ``params:`` inputs. Facts of the data are stated once:
:data:`DEPRECATED` lists the former keys that now follow from another one.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, create_model, model_validator

from ped_pipeline.clustering.settings import ClusterSettings, DemoScoringSettings
from ped_pipeline.demo.generate import DemoSettings
from ped_pipeline.encoder.embed import EmbedSettings
from ped_pipeline.encoder.train import TrainSettings
from ped_pipeline.evaluation.calibration import CalibrationSettings
from ped_pipeline.evaluation.settings import EvaluationSettings
from ped_pipeline.parameter_model import SECTION_CONFIG, key_tree
from ped_pipeline.predict.replay import ReplaySettings
from ped_pipeline.predict.settings import PredictSettings
from ped_pipeline.scale.nested_selection import NestedSelectionSettings
from ped_pipeline.scale.search import TuneSettings
from ped_pipeline.selection.settings import ReachabilitySettings, with_dt
from ped_pipeline.trajectories import ChunkingSettings, IngestSettings
from ped_pipeline.trajectories.context import ContextSettings
from ped_pipeline.trajectories.filtering import FilterSettings
from ped_pipeline.trajectories.split import SplitSettings

# IngestSettings' keys that are top-level parameters (the others form the ``ingest`` group).
TOP_LEVEL_INGEST = ("raw_format", "frame_rate", "dt", "strict")
_INGEST = IngestSettings.__pydantic_fields__
IngestGroup = create_model(
    "IngestGroup",
    __config__=SECTION_CONFIG,
    **{name: (f.annotation, f) for name, f in _INGEST.items() if name not in TOP_LEVEL_INGEST},
)

# Former keys whose value now follows from another key: accepted (the value is used) with a
# deprecation warning that names the key to set instead.
DEPRECATED = {
    "train.model.max_len": "chunking.chunk_length (the encoder's length is the chunks')",
    "train.model.n_features": "nothing: the encoder's inputs are the chunks' feature columns",
    "reachability.options.dt": "dt (the data's sample period, parameters_data_processing.yml)",
}


class Parameters(BaseModel):
    """The whole parameter tree of a run: the top-level keys and one section class per group."""

    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True)

    raw_dir: Annotated[
        str | None,
        Field(description="where the raw recordings are (default: the demo's folder)"),
    ] = None
    raw_format: Any = _INGEST["raw_format"]
    frame_rate: Any = _INGEST["frame_rate"]
    dt: Any = _INGEST["dt"]
    strict: Any = _INGEST["strict"]
    intersections: Annotated[
        dict[str, Any] | None,
        Field(
            description="per intersection: recordings (glob patterns), map (relative to raw_dir) "
            "and regions (relative to the project) of the labeling oracle"
        ),
    ] = None
    ingest: IngestGroup = Field(default_factory=IngestGroup)
    filter: FilterSettings = Field(default_factory=FilterSettings)
    chunking: ChunkingSettings = Field(default_factory=ChunkingSettings)
    split: SplitSettings = Field(default_factory=SplitSettings)
    context: ContextSettings = Field(default_factory=ContextSettings)
    demo: DemoSettings = Field(default_factory=DemoSettings)
    demo_scoring: DemoScoringSettings = Field(default_factory=DemoScoringSettings)
    train: TrainSettings = Field(default_factory=TrainSettings)
    embed: EmbedSettings = Field(default_factory=EmbedSettings)
    cluster: ClusterSettings = Field(default_factory=ClusterSettings)
    reachability: ReachabilitySettings = Field(default_factory=ReachabilitySettings)
    evaluation: EvaluationSettings = Field(default_factory=EvaluationSettings)
    calibration: CalibrationSettings = Field(default_factory=CalibrationSettings)
    tune: TuneSettings = Field(default_factory=TuneSettings)
    nested_selection: NestedSelectionSettings = Field(default_factory=NestedSelectionSettings)
    predict: PredictSettings = Field(default_factory=PredictSettings)
    replay: ReplaySettings = Field(default_factory=ReplaySettings)

    @model_validator(mode="before")
    @classmethod
    def _derive(cls, data: Any) -> Any:
        """``reachability.options.dt`` follows from ``dt`` (unless the deprecated key is set)."""
        if isinstance(data, Mapping) and "reachability" in data:
            dt = data.get("dt", _INGEST["dt"].default)
            data = {**data, "reachability": with_dt(data["reachability"] or {}, dt)}
        return data

    @model_validator(mode="after")
    def _check_ingest(self) -> Parameters:
        self.ingest_settings()  # the top-level keys and the group, checked together
        return self

    @model_validator(mode="after")
    def _check_predict_level(self) -> Parameters:
        """The predictor's level must be one its λ table will hold (a level of calibration)."""
        self.predict.check_level(self.calibration.levels)
        return self

    def ingest_settings(self) -> IngestSettings:
        """The top-level ingest keys and the ``ingest`` group as one :class:`IngestSettings`."""
        return IngestSettings.from_params(
            raw_format=self.raw_format,
            frame_rate=self.frame_rate,
            dt=self.dt,
            strict=self.strict,
            ingest=self.ingest.model_dump(),
        )


def known_keys() -> dict[str, Any]:
    """The key tree of every parameter (a mapping typed as free-form: ``{}``, any key)."""
    return key_tree(Parameters)


def free_form_paths(tree: Mapping[str, Any] | None = None, prefix: str = "") -> Iterator[str]:
    """The dotted paths of the free-form mappings (``cluster.hdbscan``, ``tune.space``, …)."""
    for name, sub in (known_keys() if tree is None else tree).items():
        if isinstance(sub, dict):
            yield from (
                [f"{prefix}{name}"] if not sub else free_form_paths(sub, f"{prefix}{name}.")
            )
