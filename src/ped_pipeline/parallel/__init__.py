"""The map over instances (a process pool or Ray tasks): no selection or evaluation import, so
every layer above may use it."""

from ped_pipeline.parallel.process_pool import map_instances, worker_count

__all__ = ["map_instances", "worker_count"]
