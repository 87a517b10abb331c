"""The ``reachability:`` parameters: the selection engine's settings, the core's options and the
region settings, one section class (docs/selection.md). Every key's type, default and meaning is
stated here; an unknown key or a bad value is a one-line error naming it."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict
from typing import Annotated, Any

from pydantic import Field, model_validator

from ped_pipeline.forecast import LearnedCentreSettings
from ped_pipeline.parameter_model import keyword_inputs, section, without_nulls
from ped_pipeline.reachability import ReachabilityOptions

from .oracle import HEADING_TOLERANCE, LABELING_ZONE
from .physics import CAUSAL_ROWS, PHYSICS_FRAMES, V0_ESTIMATORS
from .regions import CROSSWALK_MARGIN, SIDEWALK_WIDTH

PHYSICS = "physics"
# The physics bound's box centred on a learned forecast (selection.learned_centre): like physics,
# the engine's own, no method-table entry.
LEARNED_CENTRE = "learned_centre"
BOX_METHODS = (PHYSICS, LEARNED_CENTRE)
LABELING = "labeling"  # the one method that needs the oracle label of the observed chunk
RAW = "raw_clusters"
TRANSFORMER = "transformer_clusters"
CONTEXT = "context_clusters"  # the cluster space restricted to the pedestrian's context group
# Every selection method a method table can hold (``selection.methods.methods``), besides physics.
METHOD_NAMES = ("baseline", LABELING, "all_history", RAW, TRANSFORMER, CONTEXT)
INPUT_ANCHORS = ("history", "pedestrian")
CV_BY = ("track", "intersection")  # reachability.cv_by: what a cross-validation fold leaves out
# Where the per-instance map runs: the local process pool or Ray tasks (docs/scale.md).
BACKENDS = ("process", "ray")
# The one display label of each method id (the paper's names): every table and figure shows these;
# data (CSV, JSON, Parquet, MLflow keys) keeps the ids (docs/runs.md, "One name per method").
METHOD_LABELS = {
    "baseline": "Baseline",
    "labeling": "Labeling",
    "all_history": "All history",
    RAW: "Non-encoded",
    TRANSFORMER: "Transformer",
    CONTEXT: "Context clusters",
    PHYSICS: "Physics bound",
    LEARNED_CENTRE: "Learned centre",
}


def method_label(method: str) -> str:
    """The display label of a method id (the id itself for a method without one)."""
    return METHOD_LABELS.get(method, method)


Matrix = tuple[tuple[float, ...], ...]


@section("reachability.baseline")
class BaselineSettings:
    """``reachability.baseline``: the baseline's location filter."""

    zone_generators: Annotated[
        Matrix | None,
        Field(description="the polyline must pass through <p0, G>; null: options.x0_generators"),
    ] = None


@section("reachability.labeling")
class LabelingSettings:
    """``reachability.labeling``: the labeling oracle's location and heading filters (paper)."""

    zone_generators: Annotated[Matrix, Field(description="location filter <p0, G>")] = LABELING_ZONE
    heading_tolerance: Annotated[
        float, Field(description="rad, a chunk's heading within this of the pedestrian's")
    ] = HEADING_TOLERANCE

    @model_validator(mode="before")
    @classmethod
    def _nulls_are_defaults(cls, data: Any) -> Any:
        return without_nulls(data)


@section("reachability.physics")
class PhysicsSettings:
    """``reachability.physics``: the physics bound."""

    a_max: Annotated[
        float | str,
        Field(description="m/s² per axis, or auto: the smallest a_max reaching target at 4.8 s"),
    ] = 0.5
    target: Annotated[
        float, Field(description="coverage a_max: auto reaches on the validation tracks")
    ] = 0.95
    frame: Annotated[
        str,
        Field(description=f"{PHYSICS_FRAMES}: the acceleration box on the world axes or turned"),
    ] = "axis"

    @model_validator(mode="before")
    @classmethod
    def _nulls_are_defaults(cls, data: Any) -> Any:
        return without_nulls(data)

    def __post_init__(self) -> None:
        if not (self.a_max == "auto" or (isinstance(self.a_max, int | float) and self.a_max >= 0)):
            raise ValueError(f"physics.a_max must be a number ≥ 0 or 'auto', got {self.a_max!r}")
        if self.frame not in PHYSICS_FRAMES:
            raise ValueError(
                f"reachability.physics.frame must be one of {PHYSICS_FRAMES}, got {self.frame!r}"
            )


@section("reachability.regions")
class RegionSettings:
    """``reachability.regions``: how regions are derived from lanelet2 maps (m)."""

    sidewalk_width: Annotated[
        float, Field(description="m, band around the carriageway (reference code)")
    ] = SIDEWALK_WIDTH
    crosswalk_margin: Annotated[
        float, Field(description="m, map crosswalks widened into the road")
    ] = CROSSWALK_MARGIN


# The engine's former flat names of nested keys (``SelectionSettings(a_max=...)``).
FLAT_NAMES = {
    "baseline_zone": ("baseline", "zone_generators"),
    "labeling_zone": ("labeling", "zone_generators"),
    "heading_tolerance": ("labeling", "heading_tolerance"),
    "a_max": ("physics", "a_max"),
    "a_max_target": ("physics", "target"),
    "physics_frame": ("physics", "frame"),
}


def _nest_flat_names(kwargs: dict[str, Any]) -> dict[str, Any]:
    """The engine's former flat keywords (``a_max=...``) moved into their groups (``physics``)."""
    for flat, (group, key) in FLAT_NAMES.items():
        if flat in kwargs:
            given = kwargs.get(group) or {}
            given = given if isinstance(given, Mapping) else asdict(given)
            kwargs[group] = {**given, key: kwargs.pop(flat)}
    return kwargs


@section("reachability")
class ReachabilitySettings:
    """The whole ``reachability:`` section: the engine's settings (``methods`` … ``physics``),
    the core's ``options`` (:class:`~ped_pipeline.reachability.ReachabilityOptions`) and the
    ``regions``. Parsed once per run (the ``method_resources`` node) and passed on."""

    methods: Annotated[
        tuple[str, ...],
        Field(description="names of the method table (+ all_history), physics, learned_centre"),
    ] = ("baseline", "labeling", PHYSICS)
    history: Annotated[
        str,
        Field(
            description="continuation: the rows after the matched chunk's end; matched: the paper"
        ),
    ] = "continuation"
    steps: Annotated[int, Field(ge=1, description="R_1..R_steps ahead of p0")] = 48
    intersections: Annotated[
        tuple[str, ...] | None,
        Field(description="evaluate only these intersections' tracks (null: all)"),
    ] = None
    cv_folds: Annotated[
        int | None, Field(description="null: test split only; F: F-fold cross-validation")
    ] = None
    cv_by: Annotated[
        str,
        Field(description=f"{CV_BY}: what a cross-validation fold leaves out (with cv_folds)"),
    ] = "track"
    n_jobs: Annotated[
        int, Field(description="process pool size (-1: all cores, 1: no pool); local Ray's cores")
    ] = 1
    backend: Annotated[
        str, Field(description=f"{BACKENDS}: a local process pool or Ray tasks (docs/scale.md)")
    ] = "process"
    seed: Annotated[int, Field(description="fold assignment")] = 42
    progress: Annotated[
        bool, Field(description="a tqdm bar on a terminal, else a log line every 30 s")
    ] = True
    input_anchor: Annotated[
        str,
        Field(description="history: chunks as recorded; pedestrian: inputs u_i[k] - u_i[0] + v0"),
    ] = "history"
    v0: Annotated[
        str,
        Field(description="v0 of the physics bound and the anchor: measured | causal"),
    ] = "measured"
    v0_rows: Annotated[
        int, Field(description="causal v0: backward difference over this many observed rows")
    ] = CAUSAL_ROWS
    baseline: BaselineSettings = Field(default_factory=BaselineSettings)
    labeling: LabelingSettings = Field(default_factory=LabelingSettings)
    physics: PhysicsSettings = Field(default_factory=PhysicsSettings)
    learned_centre: LearnedCentreSettings = Field(default_factory=LearnedCentreSettings)
    regions: RegionSettings = Field(default_factory=RegionSettings)
    options: Annotated[
        ReachabilityOptions,
        Field(description="ped_pipeline.reachability.ReachabilityOptions (docs/method.md §4)"),
    ] = Field(default_factory=ReachabilityOptions)

    @model_validator(mode="before")
    @classmethod
    def _flat_names(cls, data: Any) -> Any:
        return keyword_inputs(data, _nest_flat_names)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        if self.history not in ("matched", "continuation"):
            raise ValueError(f"history must be 'matched' or 'continuation', got {self.history!r}")
        unknown = [m for m in self.methods if m not in BOX_METHODS and m not in METHOD_NAMES]
        if unknown:
            raise ValueError(
                f"unknown methods {unknown}; known: {sorted(METHOD_NAMES)} and {BOX_METHODS}"
            )
        for key, value, allowed in (
            ("input_anchor", self.input_anchor, INPUT_ANCHORS),
            ("v0", self.v0, V0_ESTIMATORS),
        ):
            if value not in allowed:
                raise ValueError(f"reachability.{key} must be one of {allowed}, got {value!r}")
        if self.a_max == "auto" and (self.v0, self.physics_frame) != ("measured", "axis"):
            raise ValueError(
                "physics.a_max: auto calibrates with v0: measured and physics.frame: axis; set a "
                "number for a_max with these options"
            )
        if self.backend not in BACKENDS:
            raise ValueError(
                f"reachability.backend must be one of {BACKENDS}, got {self.backend!r}"
            )
        if self.cv_folds is not None and int(self.cv_folds) < 2:
            raise ValueError(f"cv_folds must be null or an integer ≥ 2, got {self.cv_folds!r}")
        if self.cv_by not in CV_BY:
            raise ValueError(f"reachability.cv_by must be one of {CV_BY}, got {self.cv_by!r}")
        if self.cv_by == "intersection" and self.cv_folds is None:
            raise ValueError(
                "reachability.cv_by: intersection is a cross-validation: set reachability.cv_folds "
                "(any integer ≥ 2; the folds are then the intersections)"
            )

    @property
    def selection(self) -> ReachabilitySettings:
        """The engine's settings: this section (the name of the former part)."""
        return self

    @property
    def selectors(self) -> tuple[str, ...]:
        """The methods that select history (every method but the engine's boxes)."""
        return tuple(m for m in self.methods if m not in BOX_METHODS)

    # The engine's flat names of the nested keys (FLAT_NAMES).
    @property
    def baseline_zone(self) -> Matrix | None:
        return self.baseline.zone_generators

    @property
    def labeling_zone(self) -> Matrix:
        return self.labeling.zone_generators

    @property
    def heading_tolerance(self) -> float:
        return self.labeling.heading_tolerance

    @property
    def a_max(self) -> float | str:
        return self.physics.a_max

    @property
    def a_max_target(self) -> float:
        return self.physics.target

    @property
    def physics_frame(self) -> str:
        return self.physics.frame


def with_dt(reachability: Mapping[str, Any], dt: float) -> dict[str, Any]:
    """The ``reachability`` parameters with ``options.dt`` = the data's sample period ``dt``
    (stated once, the top-level ``dt``), unless they still set it (a deprecated alias)."""
    options = dict(reachability.get("options") or {})
    options.setdefault("dt", dt)
    return {**reachability, "options": options}


# Former names of the one section class (documented Python names).
SelectionSettings = ReachabilitySettings
ReachabilityConfig = ReachabilitySettings
