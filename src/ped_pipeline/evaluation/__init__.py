"""The learned selection methods and the paper's results (no Kedro): cluster selectors
(``methods``, registered on import), per-fold encoder retraining (``fold_encoder``), Table I
(``table_i``), figures (``figures``) and the Tianjin scenarios (``scenarios``)."""

from ped_pipeline.evaluation.methods import (
    RAW,
    TRANSFORMER,
    ClusterMethodSettings,
    ClusterResources,
    cluster_resources,
    method_settings,
    use_resources,
)

__all__ = [
    "RAW",
    "TRANSFORMER",
    "ClusterMethodSettings",
    "ClusterResources",
    "cluster_resources",
    "method_settings",
    "use_resources",
]
