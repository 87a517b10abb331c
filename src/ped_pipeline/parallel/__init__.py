"""The map over instances across cores and machines (no Kedro): the Ray runtime
(:mod:`.runtime`, Ray through the optional extra ``ray``) and a map over batches as Ray tasks
(:mod:`.ray_map`)."""
