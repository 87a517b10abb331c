"""The map over instances across cores and machines (no Kedro, no selection or evaluation import,
so every layer above may use it): a local process pool (:mod:`.process_pool`), the Ray runtime
(:mod:`.runtime`, Ray through the optional extra ``ray``) and a map over batches as Ray tasks
(:mod:`.ray_map`)."""

from ped_pipeline.parallel.process_pool import map_instances, worker_count

__all__ = ["map_instances", "worker_count"]
