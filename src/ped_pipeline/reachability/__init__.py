"""Data-driven reachability analysis with zonotopes (plain NumPy, no Kedro; docs/method.md §4).

>>> from ped_pipeline.reachability import Zonotope, reachable_sets
"""

from .data_driven import (
    DataDrivenModel,
    ReachabilityOptions,
    ReachabilityResult,
    load_compiled,
    reachable_sets,
)
from .zonotope import SortedSupport2D, Zonotope

__all__ = [
    "DataDrivenModel",
    "ReachabilityOptions",
    "ReachabilityResult",
    "SortedSupport2D",
    "Zonotope",
    "load_compiled",
    "reachable_sets",
]
